"""Checks on evaluation results that must not pass silently."""

from __future__ import annotations

from typing import Any

__all__ = ["DIVERGED_HINT", "non_finite_runs", "report_non_finite"]

#: what a non-finite state means and what helps (docs/reliability.md)
DIVERGED_HINT = (
    "the RK4 integration is unstable when the vehicle moves fast through the water "
    "sideways or vertically (e.g. in a strong current); more integration sub-steps "
    "(task config 'substeps') extend its range"
)


def non_finite_runs(metrics: dict[str, Any]) -> list[str]:
    """``controller/run`` of every run whose trajectory has non-finite positions.

    Such a run's path-error RMS is not a number (``None`` in ``metrics.json``);
    a finite trajectory always has one.
    """
    bad = []
    for name, entry in metrics.get("controllers", {}).items():
        for run_id, m in (entry.get("runs") or {}).items():
            if m.get("path_error_rms_m") is None:
                bad.append(f"{name}/{run_id}")
    return bad


def report_non_finite(metrics: dict[str, Any], command: str) -> int:
    """Print one error line and return 1 if a run diverged; else return 0."""
    import sys

    bad = non_finite_runs(metrics)
    if not bad:
        return 0
    more = f" and {len(bad) - 1} more" if len(bad) > 1 else ""
    print(
        f"auvpf {command}: error: the simulation diverged (non-finite state) in run "
        f"{bad[0]}{more}; its metrics are null in metrics.json. {DIVERGED_HINT}",
        file=sys.stderr,
    )
    return 1
