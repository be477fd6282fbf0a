"""The Python loop of docs/deploy.md, run exactly as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "deploy.md"


def snippet() -> str:
    text = DOC.read_text(encoding="utf-8")
    m = re.search(r"<!-- snippet: deploy-loop -->\n```python\n(.*?)```", text, re.S)
    assert m is not None, f"{DOC}: no deploy-loop snippet"
    return m.group(1)


def test_snippet_is_about_twenty_lines():
    code = [ln for ln in snippet().splitlines() if ln.strip()]
    assert 15 <= len(code) <= 30
    compile(snippet(), str(DOC), "exec")


@pytest.mark.slow
def test_snippet_drives_the_paper_path_to_its_end(tmp_path, monkeypatch, capsys):
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    from auvpf.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["export", "td3", "--format", "onnx", "--out", "td3.onnx"]) == 0
    capsys.readouterr()
    exec(compile(snippet(), str(DOC), "exec"), {"__name__": "__snippet__"})
    out = capsys.readouterr().out.strip().splitlines()[-1]
    m = re.fullmatch(r"last waypoint reached: True, t = ([0-9.]+) s", out)
    assert m is not None, out
    assert 500 < float(m.group(1)) < 3000
