"""Which reset seeds serve which purpose: one table, disjoint by construction.

A reset seed picks a Part II / multi-leg path and the start state (``env.reset(seed=...)``,
or the engine's lanes). Every choice the project makes uses seeds from its own range, so
nothing is chosen on the paths it is reported on:

============================  ============  =============================================
range                         used by       for
============================  ============  =============================================
``TUNING``       0 – 499      PID tuning    the gains (``auvpf.control.tuning``: 0, 1, …)
``SHIP_VALIDATION`` 500 – 999 ``auvpf ship``  choosing the paper policies' seed (Part II)
``EVALUATION``  1000 – 1999   evaluation    ``compare`` / ``evaluate`` ``--scenario part2``
``SUITE_VAL``   2000 – 2049   ``suite:val``   every choice of the recipe (checkpoint, seed)
``SUITE_TEST``  3000 – 3099   ``suite:test``  reported only, never used to choose
============================  ============  =============================================

Training draws its episodes from JAX keys split from the training seed, not from these.
"""

from __future__ import annotations

__all__ = ["EVALUATION", "RANGES", "SHIP_VALIDATION", "SUITE_TEST", "SUITE_VAL", "TUNING"]

TUNING = range(0, 500)
SHIP_VALIDATION = range(500, 1000)
EVALUATION = range(1000, 2000)
SUITE_VAL = range(2000, 2050)
SUITE_TEST = range(3000, 3100)

#: name -> range, in the table's order
RANGES: dict[str, range] = {
    "tuning": TUNING,
    "ship_validation": SHIP_VALIDATION,
    "evaluation": EVALUATION,
    "suite_val": SUITE_VAL,
    "suite_test": SUITE_TEST,
}
