"""Where ``auvpf paper``'s time goes: its phases, cold and warm, in one run.

Run pinned to one core, e.g.::

    taskset -c 1 python benchmarks/paper_profile.py

Each ``auvpf paper`` runs in a fresh child process, as a user's command does,
with a JAX compilation cache folder of this benchmark's own: the first run
finds it empty (**cold**: every XLA compilation is done), the later ones find
it filled (**warm**: compilations are loaded from the cache; tracing and
lowering are done again, as in every new process).

The phases are timed by thin wrappers (a clock read on entry and exit; no
profiler, whose overhead on Python-heavy work such as tracing and matplotlib
was 4-5x here), in wall and CPU seconds (``time.process_time``; on a shared
machine CPU time does not count slices given to other processes):

* ``imports``: the import system (outermost imports only), wherever it runs;
* ``engine``: the rollout engine's groups (``simulate_group``), imports
  excluded, and within it from JAX's own monitoring events (wall time; the
  union of each kind's spans, so nested traces count once): ``tracing``,
  ``lowering`` (jaxpr to MLIR) and ``XLA compilation``, which holds the
  ``cache load`` (a cache hit is read and deserialised inside it); the rest
  of the engine (the stepping itself and the metrics) is the remainder;
* ``trajectory CSVs`` (``save_run``), ``figures`` (``draw_test_figures``) and
  ``view.html`` (``write_view``), imports excluded;
* ``other``: the whole command's time less the phases above.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

CHILD = r"""
import json, sys, time
W0, C0 = time.perf_counter(), time.process_time()
clock = lambda: (time.perf_counter(), time.process_time())
acc = {}        # phase -> [wall, cpu]
imp = [0.0, 0.0]  # import time so far (outermost imports)
depth = [0]
import _frozen_importlib as fi
_orig = fi._find_and_load
def _find_and_load(*a, **k):
    if depth[0]:
        return _orig(*a, **k)
    depth[0] += 1
    w, c = clock()
    try:
        return _orig(*a, **k)
    finally:
        w2, c2 = clock()
        imp[0] += w2 - w; imp[1] += c2 - c
        depth[0] -= 1
fi._find_and_load = _find_and_load

def timed(name, fn):
    def wrapper(*a, **k):
        w, c = clock(); i0 = list(imp)
        try:
            return fn(*a, **k)
        finally:
            w2, c2 = clock()
            s = acc.setdefault(name, [0.0, 0.0])
            s[0] += (w2 - w) - (imp[0] - i0[0]); s[1] += (c2 - c) - (imp[1] - i0[1])
    return wrapper

from jax import monitoring
spans = {}
def on_span(event, start, end, **kw):
    spans.setdefault(event, []).append((start, end))
monitoring.register_event_time_span_listener(on_span)
cache = [0.0]
def on_duration(event, secs, **kw):
    if event == "/jax/compilation_cache/cache_retrieval_time_sec":
        cache[0] += secs
monitoring.register_event_duration_secs_listener(on_duration)

import auvpf.evaluation.engine as engine, auvpf.evaluation.comparison as comparison
import auvpf.plotting.figures as figures, auvpf.plotting.view as view
engine.simulate_group = timed("engine", engine.simulate_group)
comparison.save_run = timed("trajectory CSVs", comparison.save_run)
figures.draw_test_figures = timed("figures", figures.draw_test_figures)
view.write_view = timed("view.html", view.write_view)
from auvpf.cli import main
import contextlib, io
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    rc = main(["paper", "--out", sys.argv[1], "--overwrite"])
W1, C1 = time.perf_counter(), time.process_time()

def union(iv):
    total, end = 0.0, None
    for a, b in sorted(iv):
        if end is None or a > end:
            total += b - a; end = b
        elif b > end:
            total += b - end; end = b
    return total

ev = {"tracing": "/jax/core/compile/jaxpr_trace_duration",
      "lowering": "/jax/core/compile/jaxpr_to_mlir_module_duration",
      "XLA compilation": "/jax/core/compile/backend_compile_duration"}
out = {"rc": rc, "total": [W1 - W0, C1 - C0], "imports": imp,
       **{k: v for k, v in acc.items()},
       **{k: [union(spans.get(e, [])), None] for k, e in ev.items()},
       "cache load": [cache[0], None]}
print(json.dumps(out))
"""

ORDER = [
    "imports", "engine", "tracing", "lowering", "XLA compilation", "cache load",
    "rest of the engine", "trajectory CSVs", "figures", "view.html", "other", "total",
]  # fmt: skip
INDENTED = ("tracing", "lowering", "XLA compilation", "cache load", "rest of the engine")


def one_run(tmp: str, env: dict[str, str]) -> dict[str, list[float | None]]:
    """The phases of one ``auvpf paper`` child process."""
    res = subprocess.run([sys.executable, "-c", CHILD, str(Path(tmp) / "paper")], env=env,
                         check=True, capture_output=True, text=True)  # fmt: skip
    out = json.loads(res.stdout.strip().splitlines()[-1])
    if out.pop("rc") != 0:
        raise SystemExit(f"auvpf paper failed: {res.stderr[-2000:]}")
    eng = out.get("engine", [0.0, 0.0])
    # the compilation span holds the cache load (a hit is deserialised inside it)
    jax_parts = sum(out[k][0] for k in ("tracing", "lowering", "XLA compilation"))
    out["rest of the engine"] = [eng[0] - jax_parts, None]
    named = ("imports", "engine", "trajectory CSVs", "figures", "view.html")
    out["other"] = [out["total"][i] - sum(out.get(k, [0.0, 0.0])[i] for k in named)
                    for i in (0, 1)]  # fmt: skip
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=3, help="runs: the first cold, the rest warm")
    p.add_argument("--json", default=None, help="also write the numbers to this file")
    a = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "AUVPF_JAX_CACHE": str(Path(tmp) / "jax-cache")}
        for i in range(a.runs):
            rows.append(one_run(tmp, env))
            w, c = rows[-1]["total"]
            print(f"run {i + 1} ({'cold' if i == 0 else 'warm'}): {w:.1f} s wall, "
                  f"{c:.1f} s CPU", flush=True)  # fmt: skip
    labels = ["cold" if i == 0 else f"warm {i}" for i in range(len(rows))]
    print("\n| phase | " + " | ".join(f"{x} wall / CPU [s]" for x in labels) + " |")
    print("|---|" + "---|" * len(rows))
    for name in ORDER:
        cells = []
        for r in rows:
            w, c = r.get(name, [0.0, 0.0])
            cells.append(f"{w:.2f}" + ("" if c is None else f" / {c:.2f}"))
        label = f"&nbsp;&nbsp;{name}" if name in INDENTED else name
        if name == "cache load":  # a part of the XLA compilation span
            label = "&nbsp;&nbsp;" + label
        print(f"| {label} | " + " | ".join(cells) + " |")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
