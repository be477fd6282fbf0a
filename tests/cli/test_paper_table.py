"""``auvpf paper``'s results table: names padded to the longest, numbers right-aligned
in their columns, and a last line that names every output written."""

from __future__ import annotations

from auvpf.cli.common import print_paper_table, print_written


def test_the_columns_line_up_whatever_the_names_and_numbers(capsys):
    metrics = {"controllers": {
        "td3-paper": {"completed": False, "path_error_rms_m": 1241.44325,
                      "chattering_index": 3.52963},
        "ddpg-residual-t": {"completed": True, "path_error_rms_m": 0.41,
                            "chattering_index": 0.123456},
        "pid": {"completed": True, "path_error_rms_m": 0.59025, "chattering_index": 0.0089},
    }}  # fmt: skip
    print_paper_table(metrics)
    lines = capsys.readouterr().out.splitlines()
    assert lines == [
        "td3-paper        completed 0/1  path error RMS 1241.443 m  chattering 3.5296 1/s",
        "ddpg-residual-t  completed 1/1  path error RMS    0.410 m  chattering 0.1235 1/s",
        "pid              completed 1/1  path error RMS    0.590 m  chattering 0.0089 1/s",
    ]
    # every column starts at the same place on every line
    for word in ("completed", "RMS", "m  chattering", "1/s"):
        assert len({ln.index(word) for ln in lines}) == 1, word


def test_a_missing_number_is_n_a_and_keeps_the_columns(capsys):
    metrics = {"controllers": {
        "a": {"completed": False, "path_error_rms_m": None, "chattering_index": None},
        "bb": {"completed": True, "path_error_rms_m": 12.5, "chattering_index": 0.5},
    }}  # fmt: skip
    print_paper_table(metrics)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "a   completed 0/1  path error RMS    n/a m  chattering    n/a 1/s"
    assert lines[1] == "bb  completed 1/1  path error RMS 12.500 m  chattering 0.5000 1/s"


def test_the_wrote_line_names_figures_runs_and_the_view_when_written(tmp_path, capsys):
    print_written(str(tmp_path))
    assert capsys.readouterr().out == (f"wrote {tmp_path}/metrics.json, {tmp_path}/report.md\n")
    (tmp_path / "figures").mkdir()
    (tmp_path / "runs").mkdir()
    (tmp_path / "view.html").write_text("<html></html>")
    print_written(str(tmp_path))
    assert capsys.readouterr().out == (
        f"wrote {tmp_path}/metrics.json, {tmp_path}/report.md, {tmp_path}/figures/, "
        f"{tmp_path}/runs/, {tmp_path}/view.html\n"
    )
