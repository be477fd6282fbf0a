"""``--help`` pages are plain text: the reST of the docstrings they are made from is
turned into the words it shows (``auvpf.cli.common.plain_text``)."""

from __future__ import annotations

import re

import pytest

from auvpf.cli import COMMANDS, build_parser
from auvpf.cli.common import plain_text


def test_roles_become_their_text():
    assert plain_text("see :mod:`auvpf.training.run` and :func:`~auvpf.a.b.load`") == (
        "see auvpf.training.run and load\n"
    )
    assert plain_text(":class:`the policy <auvpf.control.policy.Policy>` runs") == (
        "the policy runs\n"
    )
    assert plain_text(":meth:`Policy.predict` and :data:`ACTIVATIONS`") == (
        "Policy.predict and ACTIVATIONS\n"
    )


def test_backquotes_go_and_literal_blocks_keep_their_layout():
    doc = "``auvpf train``: the `curriculum`.\n\n::\n\n    auvpf train --out runs/a   # x\n"
    assert plain_text(doc) == "auvpf train: the curriculum.\n\n    auvpf train --out runs/a   # x\n"
    assert plain_text("Run it::\n\n    auvpf paper\n") == "Run it:\n\n    auvpf paper\n"
    assert plain_text("keeps a*b, x_1 and 'quotes'") == "keeps a*b, x_1 and 'quotes'\n"
    assert plain_text(None) is None


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_no_help_page_shows_rest_markup(command):
    parser = build_parser(command)
    sub = next(a for a in parser._actions if a.dest == "command")
    page = sub.choices[command].format_help()
    assert "``" not in page and not re.search(r":\w+:`", page), page
    assert "\n::\n" not in page
