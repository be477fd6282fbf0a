"""One colour per controller name, in every figure and in ``view.html``.

The shipped controllers have fixed colours (:data:`CONTROLLER_COLORS`); any
other name gets one of :data:`FALLBACK` chosen by a hash of the name
(SHA-256, so the same name has the same colour in every process and on every
machine, whatever the order of the controllers on the command line). Within one
figure two names that hash to the same colour are told apart: the later one
takes the next free colour of :data:`FALLBACK` (:func:`controller_colors`).

No controller is drawn in :data:`START_COLOR` (the start marker P0) nor in
black (the desired path and the waypoints).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable

__all__ = ["CONTROLLER_COLORS", "FALLBACK", "START_COLOR", "controller_color", "controller_colors"]

#: the shipped controllers (``auvpf paper``'s and the PID baseline)
CONTROLLER_COLORS: dict[str, str] = {
    "td3": "#1f77b4",  # blue
    "ddpg": "#d62728",  # red
    "pid": "#ff7f0e",  # orange
    "td3-paper": "#9467bd",  # purple
    "ddpg-paper": "#8c564b",  # brown
    "td3-residual": "#17becf",  # cyan
    "ddpg-residual": "#ff9896",  # salmon
    "pid-ilos": "#e7ba52",  # gold
    "pid-slow": "#7f7f00",  # olive
    "pid-slow-sphere": "#dbdb8d",  # pale olive
}
#: the start marker P0 (green; no controller has it)
START_COLOR = "#2ca02c"
#: colours of other names, by hash (none of them green, black, grey or a fixed colour)
FALLBACK: tuple[str, ...] = (
    "#e377c2",  # pink
    "#8c6d31",  # khaki
    "#bcbd22",  # olive
    "#393b79",  # indigo
    "#843c39",  # maroon
    "#7b4173",  # plum
    "#ad494a",  # brick
    "#6b6ecf",  # periwinkle
)


def _slot(name: str) -> int:
    return int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "big") % len(FALLBACK)


def controller_color(name: str) -> str:
    """The colour of controller ``name`` (hex ``#rrggbb``)."""
    return CONTROLLER_COLORS.get(name) or FALLBACK[_slot(name)]


def controller_colors(names: Iterable[str]) -> dict[str, str]:
    """``{name: colour}`` for the controllers of one figure, no two names alike.

    Each name has :func:`controller_color`; a name whose hashed colour is
    already taken in this figure takes the next free one of :data:`FALLBACK`
    (in the order the names come; with more names than colours they repeat).
    """
    out: dict[str, str] = {}
    names = list(dict.fromkeys(names))
    for name in names:
        if name in CONTROLLER_COLORS:
            out[name] = CONTROLLER_COLORS[name]
    used = set(out.values())
    for name in names:
        if name in out:
            continue
        k = _slot(name)
        for step in range(len(FALLBACK)):
            color = FALLBACK[(k + step) % len(FALLBACK)]
            if color not in used:
                break
        else:
            color = FALLBACK[k]
        out[name] = color
        used.add(color)
    return {name: out[name] for name in names}
