"""Options and output helpers shared by several commands (``evaluate``, ``compare``, ...)."""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

from auvpf.evaluation.scenarios import PART2_SEED_START, make_scenario, parse_current

__all__ = [
    "COMPARISON_FILES",
    "add_obstacles_argument",
    "add_pdf_argument",
    "add_precision_argument",
    "add_run_arguments",
    "add_scenario_arguments",
    "add_trajectory_argument",
    "add_vehicle_argument",
    "cli_value",
    "compare_and_report",
    "figure_formats",
    "int_range",
    "log",
    "parse_max_time",
    "parse_seed_list",
    "plain_text",
    "print_paper_table",
    "print_summary",
    "print_written",
    "scenario_from_args",
]

#: what every ``evaluate`` / ``compare`` / ``paper`` output holds (checked before computing:
#: a folder or a symbolic link in their place is refused; ``auvpf.storage.check_output``)
COMPARISON_FILES = ("metrics.json", "report.md")


def cli_value(text: str) -> Any:
    """The value of a command line's ``KEY=VALUE`` (``auvpf.mapping.read_value``: JSON,
    else the text), with ``none`` read as JSON's ``null`` (what the messages of an unset
    field such as ``task.turn_speed`` call it)."""
    from auvpf.mapping import read_value

    return None if text.strip().lower() == "none" else read_value(text)


#: ``:role:`text```, ``:role:`~a.b.c```, ``:role:`title <target>```
_ROLE = re.compile(r":[\w:.-]+:`(~?)([^`<]*?)\s*(?:<[^`>]*>)?`")


def _role_text(m: re.Match[str]) -> str:
    text = m.group(2)
    return text.rsplit(".", 1)[-1] if m.group(1) else text


def plain_text(doc: str | None) -> str | None:
    """A reST docstring as the plain text of a ``--help`` page.

    Roles become their text (``:mod:`auvpf.x``` -> ``auvpf.x``; ``:func:`~a.b``` -> ``b``;
    ``:class:`T <a.T>``` -> ``T``), double and single backquotes are dropped, a line of
    ``::`` alone is dropped and a paragraph's closing ``::`` becomes ``:``; the layout
    (indented examples, line breaks) is kept for ``RawTextHelpFormatter``.
    """
    if doc is None:
        return None
    text = _ROLE.sub(_role_text, doc)
    text = re.sub(r"``([^`]+)``", r"\1", text)
    text = re.sub(r"(?<![\w`])`([^`\n]+)`(?![\w`])", r"\1", text)
    text = re.sub(r"(?m)^[ \t]*::[ \t]*\n", "", text)
    text = re.sub(r"(?m)(\S)::[ \t]*$", r"\1:", text)
    return re.sub(r"\n{3,}", "\n\n", text).strip("\n") + "\n"


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """The scenario and output options shared by ``evaluate`` and ``compare``."""
    p.add_argument("--scenario", required=True, metavar="paper|part2|suite:NAME|FILE",
                   help="the paper's test path, seeded Part II random paths, a suite "
                        "(suite:val, suite:test: multi-leg paths; suite:families-val, "
                        "suite:families-test, suite:FAMILY-val: the path families, "
                        "docs/evaluation.md), or a path file (CSV x,y,z / YAML / JSON, "
                        "start point first)")  # fmt: skip
    p.add_argument("--seeds", type=int_range(1, MAX_RUNS, "runs"), default=None, metavar="N",
                   help=f"number of runs, 1 to {MAX_RUNS} (part2: default 10; a FILE: "
                        "default 1)")  # fmt: skip
    p.add_argument("--seed-start", type=int_range(0, MAX_SEED - MAX_RUNS, "a reset seed"),
                   default=PART2_SEED_START, metavar="S",
                   help=f"first reset seed of the runs (default {PART2_SEED_START}; "
                        "the PID was tuned on seeds below 1000)")  # fmt: skip
    add_run_arguments(p)
    add_obstacles_argument(p)
    p.add_argument("--no-figures", action="store_true", help="skip Figs. 7-10")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines on stderr (one per run and per engine group); "
                        "the summary and errors are still printed")  # fmt: skip
    add_pdf_argument(p)
    add_precision_argument(p)


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """``--current``, ``--max-time``, ``--vehicle``, ``--out`` and ``--overwrite``: how each
    run is made and where its results go (``evaluate``, ``compare``, ``frontier``)."""
    p.add_argument("--current", default=None, metavar="VX,VY,VZ",
                   help="constant ocean current in the earth frame [m/s]")  # fmt: skip
    p.add_argument("--max-time", type=parse_max_time, default=3000.0, metavar="SECONDS",
                   help="time limit of a run (default 3000 s)")  # fmt: skip
    add_vehicle_argument(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--overwrite", action="store_true",
                   help="write into an existing non-empty folder, replacing only this "
                        "command's files")  # fmt: skip


def add_obstacles_argument(p: argparse.ArgumentParser) -> None:
    """``--obstacles FILE``: a scenario file's obstacles and seabed added to every run
    (``evaluate``, ``compare``, ``robustness``, ``simulate``; docs/obstacles.md)."""
    p.add_argument("--obstacles", default=None, metavar="FILE",
                   help="add the obstacles: and seabed: of a YAML/JSON scenario file to "
                        "every run of the scenario (docs/obstacles.md)")  # fmt: skip


def add_pdf_argument(p: argparse.ArgumentParser) -> None:
    """``--pdf``: each figure as PDF beside its PNG (``evaluate``, ``compare``, ``paper``,
    ``plot-training``)."""
    p.add_argument("--pdf", action="store_true",
                   help="write each figure as PDF too (PNG alone by default)")  # fmt: skip


def figure_formats(args: argparse.Namespace) -> tuple[str, ...]:
    """The figure formats that ``--pdf`` asks for."""
    return ("png", "pdf") if getattr(args, "pdf", False) else ("png",)


def add_precision_argument(p: argparse.ArgumentParser) -> None:
    """``--precision float64|float32``: the MLP lanes' arithmetic (``compare``,
    ``evaluate``, ``robustness``)."""
    p.add_argument("--precision", choices=("float64", "float32"), default="float64",
                   help="arithmetic of the learned controllers' lanes: float64 (default) is "
                        "the Gymnasium loop's run; float32 is 1.4-2x as fast, within "
                        "float32 rounding per step (docs/evaluation.md, Precision)")  # fmt: skip


def add_vehicle_argument(p: argparse.ArgumentParser) -> None:
    """``--vehicle NAME|FILE`` (``simulate``, ``evaluate``, ``compare``, ``tune-pid``)."""
    p.add_argument("--vehicle", default=None, metavar="NAME|FILE",
                   help="the vehicle: a shipped name or a parameter TOML (default "
                        "remus100); the PID takes its limits, a policy trained for other "
                        "limits is refused")  # fmt: skip


#: the longest run a user can ask for [s]: 1,000,000 control steps (28 h of simulated
#: time; the float32 clock still resolves a 0.1 s step to 8 % there)
MAX_TIME_S = 100_000.0
#: the most runs (or paths) one command evaluates: 10,000 (the engine keeps 8 bytes a
#: step of every run on the host, 2.4 GB for 10,000 runs of 30,000 steps)
MAX_RUNS = 10_000
#: the largest seed (a reset seed or a training seed): numpy's and JAX's 32-bit seeds
MAX_SEED = 2**31 - 1


def parse_max_time(text: str) -> float:
    """``--max-time``: seconds, from one control step (0.1 s) to :data:`MAX_TIME_S`."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not (0.1 <= value <= MAX_TIME_S):  # NaN fails too
        raise argparse.ArgumentTypeError(
            f"{text!r}: must be at least 0.1 s (one control step) and at most "
            f"{MAX_TIME_S:.0f} s (1,000,000 control steps)"
        )
    return value


def int_range(low: int, high: int, what: str = "") -> Any:
    """An argparse ``type``: an integer in [low, high], else a one-line error."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(
                f"{value} is outside [{low}, {high}]{f' ({what})' if what else ''}"
            )
        return value

    parse.__name__ = "integer"
    return parse


def parse_seed_list(text: str, option: str = "--seeds") -> list[int]:
    """``0,1,2``: distinct integer seeds in [0, :data:`MAX_SEED`]; a one-line error for an
    empty item, a non-integer, a seed out of range or a seed given twice."""
    seeds = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            raise ValueError(f"{option} {text!r}: an empty item (expected e.g. 0,1,2)")
        try:
            seed = int(item)
        except ValueError:
            raise ValueError(f"{option} {text!r}: {item!r} is not an integer seed") from None
        if not 0 <= seed <= MAX_SEED:
            raise ValueError(f"{option} {text!r}: seed {seed} is outside [0, {MAX_SEED}]")
        if seed in seeds:
            raise ValueError(f"{option} {text!r}: seed {seed} appears twice")
        seeds.append(seed)
    return seeds


def scenario_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~auvpf.evaluation.scenarios.Scenario` the options describe."""
    fixed = str(args.scenario) == "paper" or str(args.scenario).startswith("suite:")
    if fixed and getattr(args, "seed_start", PART2_SEED_START) != PART2_SEED_START:
        raise ValueError(
            f"--seed-start {args.seed_start}: scenario {args.scenario!r} has fixed paths and "
            "seeds of its own (--seed-start is for part2 and path files)"
        )
    from auvpf.evaluation.obstacle_scenarios import add_obstacles

    scenario = make_scenario(args.scenario, seeds=args.seeds, seed_start=args.seed_start,
                             current=parse_current(args.current), max_time_s=args.max_time,
                             vehicle=args.vehicle)  # fmt: skip
    return add_obstacles(scenario, getattr(args, "obstacles", None))


def log(msg: str) -> None:
    """A progress line on stderr (stdout carries the results)."""
    print(msg, file=sys.stderr)


def add_trajectory_argument(p: argparse.ArgumentParser) -> None:
    """``--save-trajectories`` (shared by ``evaluate`` and ``compare``)."""
    p.add_argument("--save-trajectories", action="store_true",
                   help="write every run's trajectory.csv (default: only the runs the "
                        "figures draw)")  # fmt: skip


def compare_and_report(controllers: dict[str, Any], scenario: Any,
                       args: argparse.Namespace, command: str) -> int:  # fmt: skip
    """``run_comparison`` with the options ``evaluate`` and ``compare`` share, the summary
    lines, and exit status 1 if a result is non-finite (``auvpf.evaluation.checks``)."""
    from auvpf.evaluation.checks import report_non_finite
    from auvpf.evaluation.comparison import run_comparison
    from auvpf.storage import invoked_command

    metrics = run_comparison(controllers, scenario, args.out, overwrite=args.overwrite,
                             figures=not args.no_figures, command=invoked_command(),
                             log=None if getattr(args, "quiet", False) else log,
                             save_trajectories=args.save_trajectories,
                             precision=args.precision,
                             figure_formats=figure_formats(args))  # fmt: skip
    print_summary(metrics, args.out)
    return report_non_finite(metrics, command)


def print_summary(metrics: dict[str, Any], out: str) -> None:
    """One aligned line per controller of ``metrics.json`` (its completions as a count, the
    mean RMS and completion time over its runs), then every output it wrote."""
    ctrl = metrics["controllers"]
    width = max((len(n) for n in ctrl), default=0)
    for name, m in ctrl.items():
        runs = m.get("runs") or {}
        n = len(runs) or 1
        done = (sum(1 for r in runs.values() if r.get("completed")) if runs
                else int(bool(m.get("completed"))))  # fmt: skip
        rms = m.get("path_error_rms_m")
        t = m.get("completion_time_s")
        mean = "mean " if n > 1 else ""
        print(f"{name:<{width}}  completed {done}/{n}  {mean}path error RMS "
              f"{'n/a' if rms is None else f'{rms:.3f} m'}  {mean}completion time "
              f"{'n/a' if t is None else f'{t:.1f} s'}")  # fmt: skip
    print_written(out)


def print_written(out: str) -> None:
    """The last line of ``evaluate``, ``compare`` and ``paper``: every output they wrote
    (``metrics.json``, ``report.md`` and, where written, ``figures/``, ``runs/``,
    ``view.html``)."""
    from pathlib import Path

    written = [f"{out}/metrics.json", f"{out}/report.md"]
    kept = ("figures/", "runs/", "view.html")
    written += [f"{out}/{p}" for p in kept if (Path(out) / p).exists()]
    print("wrote " + ", ".join(written))


def print_paper_table(metrics: dict[str, Any]) -> None:
    """One line per controller of a single-run ``metrics.json`` (``auvpf paper``), the
    names padded to the longest and the numbers right-aligned in their columns."""
    ctrl = metrics["controllers"]

    def num(value: Any, digits: int) -> str:
        return "n/a" if value is None else f"{value:.{digits}f}"

    rms = {n: num(m.get("path_error_rms_m"), 3) for n, m in ctrl.items()}
    chat = {n: num(m.get("chattering_index"), 4) for n, m in ctrl.items()}
    w = max((len(n) for n in ctrl), default=0)
    wr = max((len(v) for v in rms.values()), default=0)
    wc = max((len(v) for v in chat.values()), default=0)
    for name, m in ctrl.items():
        print(f"{name:<{w}}  completed {int(bool(m.get('completed')))}/1  path error RMS "
              f"{rms[name]:>{wr}} m  chattering {chat[name]:>{wc}} 1/s")  # fmt: skip
