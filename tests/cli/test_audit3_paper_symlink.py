"""Third audit, defect 11: ``auvpf paper`` takes a folder for its own earlier output
only when nothing in it is a user's: a symbolic link (even to a same-bytes copy) is."""

from __future__ import annotations

import hashlib
import json
import os

from auvpf.cli.paper import own_earlier_output


def _earlier(out):
    out.mkdir()
    (out / "metrics.json").write_text(json.dumps({"command": "auvpf paper"}))
    (out / "report.md").write_text("# report\n")
    files = {n: hashlib.sha256((out / n).read_bytes()).hexdigest()
             for n in ("metrics.json", "report.md")}  # fmt: skip
    (out / ".auvpf-output.json").write_text(json.dumps({"files": files}))


def test_an_unchanged_earlier_output_is_recognised(tmp_path):
    _earlier(tmp_path / "p")
    assert own_earlier_output(tmp_path / "p")


def test_a_report_replaced_by_a_symlink_to_a_same_bytes_copy_is_the_users(tmp_path):
    out = tmp_path / "p"
    _earlier(out)
    copy = tmp_path / "my_report.md"
    copy.write_bytes((out / "report.md").read_bytes())
    (out / "report.md").unlink()
    os.symlink(copy, out / "report.md")
    assert not own_earlier_output(out)  # so `paper` without --overwrite refuses the folder
