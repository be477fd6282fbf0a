"""Evaluation: scenarios, rollouts, metrics, statistics and the comparison report.

See docs/evaluation.md for every metric's definition.
"""

from auvpf.evaluation.comparison import (
    PolicyGroup,
    resolve_controller,
    resolve_policy,
    run_comparison,
)
from auvpf.evaluation.metrics import compute_metrics
from auvpf.evaluation.rollout import rollout
from auvpf.evaluation.scenarios import Scenario, make_scenario
from auvpf.evaluation.scoring import score_policies
from auvpf.evaluation.stats import aggregate_runs, bootstrap_ci, iqm, stratified_bootstrap_ci
from auvpf.trajectory import Trajectory, load_run, save_run

__all__ = [
    "PolicyGroup",
    "Scenario",
    "Trajectory",
    "aggregate_runs",
    "bootstrap_ci",
    "compute_metrics",
    "iqm",
    "load_run",
    "make_scenario",
    "resolve_controller",
    "resolve_policy",
    "rollout",
    "run_comparison",
    "save_run",
    "score_policies",
    "stratified_bootstrap_ci",
]
