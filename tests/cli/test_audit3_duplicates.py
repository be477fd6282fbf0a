"""Third audit, defect 7 and the unlike-group minor case: a policy given twice (by name,
by a symlink alias or as a copy) is refused as a second seed by ``compare`` and ``ship``,
and a group of unlike controllers is not pooled as seeds."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from auvpf.cli import main
from auvpf.control.policy import save_policy
from auvpf.evaluation.controllers import resolve_controller

LAYERS = [(np.full((10, 4), 0.1, np.float32), np.zeros(4, np.float32)),
          (np.full((4, 3), 0.2, np.float32), np.zeros(3, np.float32))]  # fmt: skip


def test_the_same_shipped_policy_twice_is_refused():
    with pytest.raises(ValueError, match=r"'td3' is the same policy as 'td3'"):
        resolve_controller("td3,td3")


def test_a_symlink_alias_or_a_copy_is_the_same_policy(tmp_path):
    js = save_policy(tmp_path / "a" / "policy", LAYERS, {"algorithm": "td3"})
    os.symlink(tmp_path / "a", tmp_path / "alias")
    shutil.copytree(tmp_path / "a", tmp_path / "copy")
    for other in ("alias", "copy"):
        spec = f"{js},{tmp_path / other / 'policy.json'}"
        with pytest.raises(ValueError, match=r"is the same policy as"):
            resolve_controller(spec)


def test_unlike_controllers_are_not_pooled_as_seeds():
    with pytest.raises(ValueError, match=r"'pid' differs from 'td3' in its class"):
        resolve_controller("td3,pid")
    with pytest.raises(ValueError, match=r"'ddpg' differs from 'td3' in its algorithm"):
        resolve_controller("td3,ddpg")


def test_compare_refuses_a_duplicate_in_one_line(tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["compare", "a=td3,td3", "--scenario", "paper", "--max-time", "10",
                 "--out", str(out)])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "is the same policy as" in err.strip().splitlines()[-1]
    assert not out.exists()


def test_ship_refuses_a_run_given_twice_before_scoring(tmp_path, capsys):
    run = tmp_path / "R"
    run.mkdir()
    os.symlink(run, tmp_path / "alias")
    for runs in ([run, run, run], [run, tmp_path / "alias"]):
        code = main(["ship", "d", *map(str, runs), "--out-dir", str(tmp_path / "ship")])
        assert code == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        assert "appears twice" in err.strip().splitlines()[-1]
    assert not (tmp_path / "ship").exists()
