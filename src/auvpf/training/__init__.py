"""Training: the jitted chunk, the two-part curriculum, checkpoints and run folders."""
