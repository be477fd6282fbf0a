"""Gymnasium environments of the paper: Part I, Part II and the test path.

The physics, guidance, observation, filter and reward are the pure core of
:mod:`auvpf.tasks`; this module only wraps it in Gymnasium's API (one jitted
call per step, with the state kept as one flat array on the device).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from auvpf.envs.common import (
    SLICES,
    build_core,
    check_action,
    compiled,
    overrides_from_options,
    unpack_info,
    unpack_reset,
)
from auvpf.tasks.core import TaskCore, waypoints_array

__all__ = ["AUVEnv", "AttitudeTrackingEnv", "PaperPathEnv", "PathFollowingEnv"]

_SPEC_DOC = """
    ## Action Space
    ``Box(-1, 1, (3,), float32)``, mapped affinely onto the actuator limits
    (eq. 12) and then filtered (eq. 13, T_f = 0.2 s) on τ_q and τ_r:

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | 0 | surge force τ_u | 0 | 10 | N |
    | 1 | pitch torque τ_q | -5 | 5 | N m |
    | 2 | yaw torque τ_r | -5 | 5 | N m |

    An action with NaN or outside [-1, 1] raises ``ValueError``; the state is
    left as it was.

    ## Observation Space
    ``Box(-inf, inf, (10,), float32)``, eq. (8), each entry divided by its
    maximum (eq. 11, defaults below, option ``obs_max``):

    | Num | Observation | Max (divisor) | Unit |
    |-----|-------------|---------------|------|
    | 0 | surge u | 2.5 | m/s |
    | 1 | sway v | 0.5 | m/s |
    | 2 | heave w | 0.5 | m/s |
    | 3 | pitch rate q | 0.5 | rad/s |
    | 4 | yaw rate r | 0.5 | rad/s |
    | 5 | pitch θ | π/2 | rad |
    | 6 | heading ψ | π | rad |
    | 7 | pitch error θ_e = θ_d − θ | π | rad |
    | 8 | heading error ψ_e = wrap(ψ_d − ψ) (eq. 10) | π | rad |
    | 9 | surge error u_e = u_d − u | 2.5 | m/s |

    ## Rewards
    r = r_pf + r_s (eq. 16) with
    r_pf = −(k_pf(|θ_e| + |ψ_e| + |u_e|) + k1 atan(θ_e²) + k2 atan(ψ_e²) + k3 atan(u_e²))
    and r_s = −c1(|τ_q| + |τ_q'|) − c2(|τ_r| + |τ_r'|), τ normalised by its limit
    and τ' its change per second; k_pf = 3, k1 = k2 = 10, k3 = 30, c1 = c2 = 0.1
    (option ``reward_weights``). Every term is in ``info["reward_terms"]``.

    ## Arguments
    ``vehicle`` (name, parameter file or VehicleParams), ``config`` (a
    TaskConfig), ``current`` ([V_x, V_y, V_z] m/s, earth frame),
    ``lookahead`` (Δ, m), ``switch_radius`` (R_T, m), ``filter_time_constant``
    (T_f, s), ``reward_weights`` and ``obs_max`` (dicts or dataclasses).
    Reset ``options`` may set ``psi``, ``theta``, ``u``, ``u_d``.

    ## Info
    ``time``, ``eta`` [x, y, z, θ, ψ], ``nu`` [u, v, w, q, r], ``tau`` (applied,
    N and N m), ``action`` (commanded), ``waypoint_index`` (index of the
    targeted waypoint in ``env.unwrapped.waypoints``, P0 = 0), ``theta_d``,
    ``psi_d``, ``u_d``, ``theta_e``, ``psi_e``, ``u_e``, ``along_track_error``,
    ``horizontal_cross_track_error``, ``vertical_track_error``,
    ``path_error`` (3D distance to the path, m), ``reward_terms``,
    ``is_success``.

    ## Version History
    * v0: initial version.
"""


class AUVEnv(gym.Env[np.ndarray, np.ndarray]):
    """Base class: a Gymnasium view of one :class:`~auvpf.tasks.TaskCore`."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "render_fps": 10}
    KIND: ClassVar[str] = "path"

    def __init__(self, **kwargs: Any) -> None:
        self._kwargs = dict(kwargs)
        self.core: TaskCore = build_core(self.KIND, **kwargs)
        self._fns = compiled(self.core)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.core.obs_size,), np.float32)
        self._flat: Any = None
        self._waypoints: np.ndarray | None = waypoints_array(self.core)

    # ----------------------------------------------------------------- helpers
    @property
    def waypoints(self) -> np.ndarray:
        """The current episode's path, shape (N, 3), P0 (the start) first [m]."""
        if self._waypoints is None:
            raise RuntimeError("call reset() first: this task draws its path at reset")
        return self._waypoints

    @property
    def state(self) -> Any:
        """The core's :class:`~auvpf.tasks.EnvState` of the running episode."""
        if self._flat is None:
            raise RuntimeError("call reset() first")
        return self._fns["unravel"](self._flat)

    # ----------------------------------------------------------------- API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        import jax

        ov = overrides_from_options(options, self.core.config)
        key = jax.random.key(int(self.np_random.integers(0, 2**31 - 1)))
        self._flat, out = self._fns["reset"](key, ov)
        out = np.asarray(out)
        if self.core.fixed_waypoints is None:
            st = self.state
            n = int(st.n_waypoints)
            self._waypoints = np.asarray(st.waypoints, dtype=np.float64)[:n]
        return unpack_reset(out)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._flat is None:
            raise RuntimeError("call reset() before step()")
        a = check_action(action)
        self._flat, out = self._fns["step"](self._flat, a)
        out = np.asarray(out)
        obs = out[SLICES["obs"]].copy()
        reward = float(out[SLICES["reward"].start])
        terminated = bool(out[SLICES["terminated"].start] > 0.5)
        return obs, reward, terminated, False, unpack_info(out)

    # ----------------------------------------------------------------- pickling
    def __getstate__(self) -> dict[str, Any]:
        return {
            "kwargs": self._kwargs,
            "flat": None if self._flat is None else np.asarray(self._flat),
            "np_random": self._np_random,
            "waypoints": self._waypoints,
        }

    def __setstate__(self, d: dict[str, Any]) -> None:
        self.__init__(**d["kwargs"])  # type: ignore[misc]
        import jax.numpy as jnp

        self._flat = None if d["flat"] is None else jnp.asarray(d["flat"])
        self._np_random = d["np_random"]
        self._waypoints = d["waypoints"]


class AttitudeTrackingEnv(AUVEnv):
    __doc__ = (
        """Part I of the curriculum: attitude and speed tracking (paper Table 2).

    ## Description
    The 5-DOF REMUS 100 must reach and hold a random desired heading ψ_d,
    pitch θ_d and surge speed u_d. There is no path: ψ_d and θ_d are constant
    over the episode.

    ## Starting State
    ψ ~ U(−π, π), θ ~ U(−15°, 15°), u ~ U(0, 1) m/s, v = w = q = r = 0;
    ψ_d ~ U(−π, π), θ_d ~ U(−15°, 15°), u_d ~ U(1, 1.5) m/s.

    ## Episode End
    Truncation only, at T_end = 350 s (``max_episode_steps=3500`` at
    registration; ``gym.make(..., max_episode_steps=N)`` changes it).
    """
        + _SPEC_DOC
    )
    KIND = "attitude"


class PathFollowingEnv(AUVEnv):
    __doc__ = (
        """Part II of the curriculum: random two-waypoint path following (Table 2).

    ## Description
    3D LOS guidance (Δ = 4 m) turns the path P0 → WP1 → WP2 into ψ_d and θ_d
    (eqs. 4-5, NED: a deeper LOS point commands nose-down); the active
    waypoint switches within R_T = 5 m (eqs. 6-7). With ``waypoints=`` (an
    (N, 3) array or a CSV/YAML/JSON file) the path is fixed instead and the
    vehicle starts at its first row.

    ## Starting State
    P0 = [0, U(0,250), U(0,50)], WP1 = [250, U(0,250), U(0,50)],
    WP2 = [500, U(0,250), U(0,50)] m; ψ ~ U(−π, π), θ ~ U(−15°, 15°),
    u ~ U(0, 1) m/s, u_d ~ U(1, 1.5) m/s (reset options override these).

    ## Episode End
    Termination when the last waypoint is within R_T (eq. 17,
    ``info["is_success"]``); truncation at T_end = 350 s
    (``max_episode_steps=3500``).
    """
        + _SPEC_DOC
    )
    KIND = "path"


class PaperPathEnv(AUVEnv):
    __doc__ = (
        """The paper's test scenario (Tables 3-4).

    ## Description
    Start at [200, 0, 80] m with ψ = θ = 0 and u = 0.2 m/s, desired surge
    1 m/s, and follow Table 4's ten waypoints (about 1,286 m of path) with
    3D LOS guidance and waypoint switching.

    ## Episode End
    Termination when waypoint 10 is within R_T; truncation after 3,000 s
    (``max_episode_steps=30000``).
    """
        + _SPEC_DOC
    )
    KIND = "paper"
