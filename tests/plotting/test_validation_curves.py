"""The validation curves of plot-training (runs trained with train.validate_every)."""

from __future__ import annotations

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.plotting.training import load_validation_run, plot_validation
from auvpf.training.validation import ValidationLog

ROW = {"part": 2, "episode": 1, "scenario": "suite:val", "runs": 50, "completed": 0,
       "path_error_rms_median_m": 1.0, "chattering_index": 0.1, "caps_smoothness": 1e-4,
       "validation_s": 1.0}  # fmt: skip


def make_seed(folder, rows):
    folder.mkdir(parents=True)
    (folder / "episodes.csv").write_text(
        "part,episode,global_step,reward,reward_avg,length,success,critic_loss,actor_loss,"
        "steps_per_s,wall_time_s\n2,1,100,-5,-5,100,0,1,1,100,1\n2,2,200,-4,-4.5,100,0,1,1,100,2\n"
    )
    log = ValidationLog(folder / "part2", 2)
    for step, rate, rms in rows:
        log.add({**ROW, "global_step": step, "completion_rate": rate, "path_error_rms_m": rms})


def test_the_curves_are_the_rows_and_their_mean_over_seeds(tmp_path):
    make_seed(tmp_path / "a", [(100, 0.5, 10.0), (200, 1.0, 2.0)])
    make_seed(tmp_path / "b", [(100, 0.7, 30.0), (200, 0.9, 4.0)])
    seeds = load_validation_run(f"{tmp_path / 'a'},{tmp_path / 'b'}")
    assert [list(s["global_step"]) for s in seeds] == [[100, 200], [100, 200]]
    fig = plot_validation({"td3": seeds})
    completion, rms = fig.axes
    lines = completion.get_lines()
    assert len(lines) == 3  # two seeds and their mean
    np.testing.assert_allclose(lines[0].get_ydata(), [50.0, 100.0])
    np.testing.assert_allclose(lines[2].get_xdata(), [1e-4, 2e-4])  # steps in millions
    np.testing.assert_allclose(lines[2].get_ydata(), [60.0, 95.0])
    np.testing.assert_allclose(rms.get_lines()[2].get_ydata(), [20.0, 3.0])
    assert rms.get_yscale() == "log"


def test_plot_training_draws_them_only_for_runs_that_validated(tmp_path, capsys):
    make_seed(tmp_path / "a", [(100, 0.5, 10.0)])
    assert main(["plot-training", f"x={tmp_path / 'a'}", "--out", str(tmp_path / "f")]) == 0
    assert (tmp_path / "f" / "fig6_validation.png").stat().st_size > 5000
    assert "fig6_validation.png" in capsys.readouterr().out
    (tmp_path / "a" / "part2" / "validation.csv").unlink()
    assert main(["plot-training", f"x={tmp_path / 'a'}", "--out", str(tmp_path / "g")]) == 0
    assert not (tmp_path / "g" / "fig6_validation.png").exists()
    assert (tmp_path / "g" / "fig6_training_rewards.png").exists()


def test_a_bad_validation_file_is_one_clear_error(tmp_path, capsys):
    make_seed(tmp_path / "a", [(100, 0.5, 10.0)])
    (tmp_path / "a" / "part2" / "validation.csv").write_text("part,global_step\n2,100\n")
    assert main(["plot-training", str(tmp_path / "a"), "--out", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err
    assert "validation.csv: missing column(s) completion_rate, path_error_rms_m" in err
    with pytest.raises(ValueError, match="missing column"):
        load_validation_run(tmp_path / "a")
