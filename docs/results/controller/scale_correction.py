"""Copy a residual policy with its correction bound scaled by k (a diagnostic, not a controller).

``python scale_correction.py POLICY K OUT_DIR`` writes the policy's pair under its own stem
(e.g. ``OUT_DIR/policy_best.{npz,json}``): the same weights, with ``task.config.residual``
(and ``residual_surge``, where set) multiplied by K, so that an evaluation applies K times
the learned correction on top of the base PID's torques. K must be > 0 (a bound of 0 is not
residual mode: the actor would act alone).
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    src, k, out = Path(argv[0]).with_suffix(""), float(argv[1]), Path(argv[2])
    meta = json.loads(src.with_suffix(".json").read_text())
    bound = meta["task"]["config"].get("residual", 0.0)
    if not bound > 0 or not k > 0:
        print(f"{src}.json: task.config.residual = {bound!r}, k = {k!r}: both must be > 0",
              file=sys.stderr)  # fmt: skip
        return 2
    meta["task"]["config"]["residual"] = bound * k
    if meta["task"]["config"].get("residual_surge") is not None:  # the surge bound, if its own
        meta["task"]["config"]["residual_surge"] *= k
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src.with_suffix(".npz"), out / f"{src.name}.npz")  # the metadata names it
    (out / f"{src.name}.json").write_text(json.dumps(meta, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
