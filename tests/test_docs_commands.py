"""Every command shown in docs/ works as written, as ``test_readme.py`` checks the README's.

Each ``auvpf ...`` line of a fenced code block in ``docs/*.md`` and ``docs/results/*.md``
(with ``\\`` continuations joined, ``# comments`` dropped and ``&&`` chains split) is
parsed by the real command line's parser: its sub-command and every option it names
exist, and every value passes the option's own check. The project files it names
exist. The cheap ones (:data:`RUN`) are then run exactly as written, in a folder where
``src/`` and ``docs/`` are those of the repository. The others need a long run or the
output of one; :data:`LONG` says which and why, and a documented command that is in
neither list fails the test, as does an entry of either list that no page shows any
more.
"""

from __future__ import annotations

import contextlib
import io
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted([*ROOT.glob("docs/*.md"), *ROOT.glob("docs/results/*.md")])
#: the project's own files a command may name (outputs such as runs/ and results/ are not)
REPO_PATH = re.compile(r"^(?:src|docs|tests|benchmarks)/[\w./-]*[\w]$")

#: commands that need a long run (training, sweeps, hundreds of rollouts) or the output
#: of one (a run folder, a comparison's metrics.json): (pattern on the command line, why)
LONG: list[tuple[str, str]] = [
    (r"^auvpf train ", "a training run (minutes to hours)"),
    (r"^auvpf sweep ", "a sweep of trainings (hours)"),
    (r"^auvpf distill ", "a distillation of the MPC (DAgger iterations: hours)"),
    (r"^auvpf ship ", "needs the run folders of trainings"),
    (r"^auvpf plot-training ", "needs the run folders of trainings"),
    (r"^auvpf robustness ", "a sweep of disturbance levels (tens of minutes)"),
    (r"^auvpf frontier ", "needs a comparison's metrics.json"),
    (r"^auvpf export runs/|^auvpf export path/to/", "needs a run folder or a policy file"),
    (r"\bruns/", "needs the run folders of trainings"),
    (r"my_path\.csv|my_options\.json", "needs the reader's own path or options file"),
    (r"--scenario (part2|suite:)", "tens to hundreds of rollouts of up to 3,000 s"),
    (r"^auvpf paper\b", "seven controllers on the test path (tests/cli/ runs it)"),
    (r"^auvpf evaluate --policy td3-residual --scenario paper --pdf",
     "a learned controller on the 3,000 s test path (tests/cli/ runs evaluate)"),
    (r"^auvpf simulate --scenario paper ", "a 3,000 s simulation step by step"),
]  # fmt: skip

#: commands run as written by :func:`test_the_cheap_commands_run_as_written`
RUN = [
    "auvpf simulate --scenario src/auvpf/data/paths/survey.csv --controller zero --steps 500",
    "auvpf evaluate --policy pid --scenario paper --out results/pid_paper",
    "auvpf export td3 --format onnx --out td3.onnx",
]


def _logical_lines(block: str) -> list[str]:
    return [ln.strip() for ln in re.sub(r"\\\n\s*", " ", block).splitlines()]


def documented_commands() -> list[tuple[str, str]]:
    """``(where, command line)`` of every ``auvpf`` / ``python`` command in the pages'
    fenced code blocks; ``where`` is ``docs/<page>.md``."""
    found = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        where = str(page.relative_to(ROOT))
        for block in re.findall(r"```[\w-]*\n(.*?)```", text, flags=re.S):
            for line in _logical_lines(block):
                line = line.removeprefix("$ ")
                try:
                    tokens = shlex.split(line, comments=True)
                except ValueError:
                    continue  # not a shell line (a TOML or Python line with a quote)
                for segment in _segments(tokens):
                    if _is_command(segment):
                        found.append((where, shlex.join(segment)))
    return found


def _segments(tokens: list[str]) -> list[list[str]]:
    out: list[list[str]] = [[]]
    for tok in tokens:
        if tok in ("&&", ";", "||", "|"):
            out.append([])
        else:
            out[-1].append(tok)
    return [s for s in out if s]


def _is_command(tokens: list[str]) -> bool:
    if tokens[0] == "auvpf":  # "auvpf sweep: error: ..." is output, not a command
        return len(tokens) > 1 and re.fullmatch(r"[a-z][\w-]*", tokens[1]) is not None
    return tokens[0] in ("python", "python3") and len(tokens) > 1


COMMANDS = documented_commands()
AUVPF = sorted({c for _, c in COMMANDS if c.startswith("auvpf ")})


def _long(command: str) -> str | None:
    return next((why for pat, why in LONG if re.search(pat, command)), None)


def test_the_pages_show_commands():
    assert len(AUVPF) > 40
    pages = {w for w, c in COMMANDS}
    assert {"docs/usage.md", "docs/evaluation.md", "docs/agents.md", "docs/deploy.md"} <= pages


@pytest.mark.parametrize("command", AUVPF)
def test_every_documented_command_parses(command):
    """The sub-command, every option and every value that argparse checks."""
    from auvpf.cli import build_parser

    argv = shlex.split(command)[1:]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.suppress(SystemExit):
        build_parser(argv[0]).parse_args(argv)
        return
    where = [w for w, c in COMMANDS if c == command]
    pytest.fail(f"{', '.join(where)}: {command}\n{err.getvalue()}")


def test_every_project_file_a_command_names_exists():
    named = {(w, tok) for w, c in COMMANDS for tok in re.split(r"[\s=,]", c)
             if REPO_PATH.match(tok)}  # fmt: skip
    assert len(named) > 10
    missing = sorted((w, p) for w, p in named if not (ROOT / p).exists())
    assert not missing, missing


def test_every_command_is_run_or_marked_and_every_marker_is_used():
    unmarked = [(w, c) for w, c in COMMANDS
                if c.startswith("auvpf ") and c not in RUN and _long(c) is None]  # fmt: skip
    assert not unmarked, f"documented commands neither run nor marked as long: {unmarked}"
    unused = [pat for pat, _ in LONG if not any(re.search(pat, c) for c in AUVPF)]
    assert not unused, f"markers that match no documented command: {unused}"
    missing = [c for c in RUN if c not in AUVPF]
    assert not missing, f"RUN names commands that no page shows: {missing}"


def test_the_python_one_liner_prints_the_retrain_command():
    (command,) = [c for _, c in COMMANDS if c.startswith("python -c ")]
    argv = shlex.split(command)
    out = subprocess.run(
        [sys.executable, *argv[1:]], capture_output=True, text=True, cwd=ROOT, check=True
    ).stdout
    assert out.startswith("auvpf train --algo td3 --seed 0 --out runs/")
    assert "agent.weight_init=" in out


def test_the_python_scripts_the_pages_run_exist():
    scripts = {shlex.split(c)[1] for _, c in COMMANDS
               if c.startswith("python ") and not c.startswith("python -")}  # fmt: skip
    assert scripts, "no python script named"
    assert all((ROOT / s).is_file() for s in scripts), scripts


@pytest.fixture
def clone_like(tmp_path, monkeypatch):
    """A folder where src/ and docs/ are the repository's, as in a fresh clone."""
    for name in ("src", "docs"):
        (tmp_path / name).symlink_to(ROOT / name)
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.slow
@pytest.mark.parametrize("command", RUN)
def test_the_cheap_commands_run_as_written(command, clone_like, capsys):
    from auvpf.cli import main

    argv = shlex.split(command)[1:]
    if argv[0] == "export":
        pytest.importorskip("onnx")
        pytest.importorskip("onnxruntime")
    assert main(argv) == 0
    out = capsys.readouterr().out
    if argv[0] == "simulate":
        assert "500" in out  # the steps it ran
    elif argv[0] == "evaluate":
        assert re.search(r"^pid\s+completed 1/1\s+path error RMS 0\.590 m", out, flags=re.M)
        assert (clone_like / "results/pid_paper/metrics.json").is_file()
    else:
        assert (clone_like / "td3.onnx").stat().st_size > 10_000
