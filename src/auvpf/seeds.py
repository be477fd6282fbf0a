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
``FAMILIES_VAL`` 4000 – 4099  ``suite:families-val``  every choice judged per family
``FAMILIES_TEST`` 5000 – 5199 ``suite:families-test`` reported per family, never used to choose
``OBSTACLES_VAL`` 6000 – 6049 ``suite:obstacles-val``  every choice among obstacles (pid-avoid)
``OBSTACLES_TEST`` 7000 – 7099 ``suite:obstacles-test`` reported only, never used to choose
============================  ============  =============================================

The family suites give each path family (:data:`auvpf.tasks.families.FAMILIES`) a block of
its own: family ``i`` (in that order) takes ``FAMILY_VAL_PATHS`` seeds from
``FAMILIES_VAL.start + FAMILY_VAL_PATHS * i`` and ``FAMILY_TEST_PATHS`` from
``FAMILIES_TEST.start + FAMILY_TEST_PATHS * i`` (room for ten families).

Training draws its episodes from JAX keys split from the training seed, not from these.
"""

from __future__ import annotations

__all__ = [
    "EVALUATION",
    "FAMILIES_TEST",
    "FAMILIES_VAL",
    "FAMILY_TEST_PATHS",
    "FAMILY_VAL_PATHS",
    "OBSTACLES_TEST",
    "OBSTACLES_VAL",
    "RANGES",
    "SHIP_VALIDATION",
    "SUITE_TEST",
    "SUITE_VAL",
    "TUNING",
]

TUNING = range(0, 500)
SHIP_VALIDATION = range(500, 1000)
EVALUATION = range(1000, 2000)
SUITE_VAL = range(2000, 2050)
SUITE_TEST = range(3000, 3100)
FAMILIES_VAL = range(4000, 4100)
FAMILIES_TEST = range(5000, 5200)
OBSTACLES_VAL = range(6000, 6050)
OBSTACLES_TEST = range(7000, 7100)
FAMILY_VAL_PATHS = 10  # validation paths per family
FAMILY_TEST_PATHS = 20  # test paths per family

#: name -> range, in the table's order
RANGES: dict[str, range] = {
    "tuning": TUNING,
    "ship_validation": SHIP_VALIDATION,
    "evaluation": EVALUATION,
    "suite_val": SUITE_VAL,
    "suite_test": SUITE_TEST,
    "families_val": FAMILIES_VAL,
    "families_test": FAMILIES_TEST,
    "obstacles_val": OBSTACLES_VAL,
    "obstacles_test": OBSTACLES_TEST,
}
