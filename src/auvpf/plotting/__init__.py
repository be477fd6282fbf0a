"""The paper's figures: training curves (Fig. 6) and test results (Figs. 7-10).

matplotlib is imported only when a figure is drawn; every figure is built on
:class:`matplotlib.figure.Figure` directly (Agg, no display needed).
"""

from auvpf.plotting.figures import (
    TEST_FIGURES,
    draw_test_figures,
    plot_errors,
    plot_inputs,
    plot_kinematic_errors,
    plot_path_3d,
    save_figure,
)
from auvpf.plotting.training import (
    load_training_run,
    moving_average,
    plot_training,
    read_episodes,
    save_training_figure,
)

__all__ = [
    "TEST_FIGURES",
    "draw_test_figures",
    "load_training_run",
    "moving_average",
    "plot_errors",
    "plot_inputs",
    "plot_kinematic_errors",
    "plot_path_3d",
    "plot_training",
    "read_episodes",
    "save_figure",
    "save_training_figure",
]
