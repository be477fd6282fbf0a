"""Typed configuration of the learning tasks (paper Tables 1-2, docs/model.md).

Every value is a frozen dataclass field with its default from the paper or
docs/model.md; a configuration file or keyword only overrides. The objects are
hashable, so they can be static arguments of ``jax.jit``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any

from auvpf.mapping import ConfigError, check_ranges, dataclass_from_mapping, ranged
from auvpf.tasks.disturbances import (  # noqa: F401  (the current limits, re-exported)
    MAX_CURRENT_HORIZONTAL,
    MAX_CURRENT_VERTICAL,
    DisturbanceConfig,
    check_current,
)
from auvpf.tasks.obstacles import ObstacleConfig
from auvpf.tasks.rewards import RewardWeights
from auvpf.tasks.sonar import SONAR_VARIANTS, SonarConfig

__all__ = [
    "CONTROLLER_FIELDS",
    "DT_RANGE",
    "FIXED_CONTROLLER_FIELDS",
    "GUIDANCE_LAWS",
    "SWITCHING_RULES",
    "ConfigError",
    "ObservationScale",
    "PathConfig",
    "RewardWeights",
    "TaskConfig",
    "from_mapping",
    "import_plugins",
]

#: task fields that belong to the controller (its input, its guidance and its action
#: filter), not to the scenario: an evaluation builds each learned controller's env with
#: its own values (a policy trained with T_f = 0 or other ``obs_max`` is evaluated, shipped
#: and exported with them)
CONTROLLER_FIELDS = (
    "observation", "theta_d_max", "guidance", "guidance_gain", "residual", "residual_surge",
    "residual_gate", "turn_speed", "turn_angle", "turn_preview", "waypoint_switching", "plugins",
    "lookahead", "filter_time_constant", "filter_surge", "obs_max", "sonar",
)  # fmt: skip

#: task fields a controller's behaviour depends on that a scenario cannot follow (the
#: evaluation steps every controller on one clock): a policy whose value differs from the
#: scenario's is refused (``auvpf.evaluation.controllers.check_compatible``)
FIXED_CONTROLLER_FIELDS = ("dt",)

#: waypoint switching rules (docs/model.md, *Switching*): ``sphere`` (eqs. 6-7) and
#: ``passing`` (intermediate waypoints also by the along-track position; the last one by
#: the sphere alone, with the LOS point held at it)
SWITCHING_RULES = ("sphere", "passing")

#: guidance laws of :mod:`auvpf.guidance.los` (docs/model.md): ``los`` (eqs. 4-5),
#: ``ilos`` (integral LOS, Børhaug, Pavlov and Pettersen 2008), ``alos`` (adaptive LOS,
#: Fossen 2023)
GUIDANCE_LAWS = ("los", "ilos", "alos")


#: how a path task's vehicle is pointed at the start (``PathConfig.start_heading``)
START_HEADINGS = ("drawn", "path")

#: range of the control and integration step Δt [s]: a control period of 100 Hz to 2 Hz
#: around the paper's 0.1 s (Table 1). A longer step is one RK4 step over the stiff
#: quadratic sway and heave damping, which diverges already near 0.1 s for a relative
#: speed above 1-1.5 m/s (docs/reliability.md); a shorter one is below any thruster's
#: bandwidth and makes an episode of 350 s more than 35,000 float32 clock steps
DT_RANGE = (0.01, 0.5)

#: physical range of a start surge speed u [m/s] (the REMUS 100 cruises at 1.5 m/s and
#: reaches about 2.5 m/s at full thrust; it cannot be pushed backwards faster than 1 m/s)
START_SPEED_RANGE = (-1.0, 3.0)
#: physical range of a desired surge speed u_d [m/s]
DESIRED_SPEED_RANGE = (0.0, 3.0)
#: the largest step count of an episode (the core's step counter is an int32)
MAX_EPISODE_STEPS = 2**31 - 1
#: the deepest ocean [m] (Challenger Deep, about 10.9 km): a depth bound of a task
MAX_DEPTH = 11_000.0


@dataclass(frozen=True)
class ObservationScale:
    """Maxima that divide each observation (eq. 11); docs/model.md defaults. Each is
    positive and at most 10 m/s (speeds), 10 rad/s (rates) or 2π rad (angles)."""

    u: float = ranged(2.5, 0.0, 10.0, unit="m/s", lo_open=True)
    v: float = ranged(0.5, 0.0, 10.0, unit="m/s", lo_open=True)
    w: float = ranged(0.5, 0.0, 10.0, unit="m/s", lo_open=True)
    q: float = ranged(0.5, 0.0, 10.0, unit="rad/s", lo_open=True)
    r: float = ranged(0.5, 0.0, 10.0, unit="rad/s", lo_open=True)
    theta: float = ranged(math.pi / 2, 0.0, 2 * math.pi, unit="rad", lo_open=True)
    psi: float = ranged(math.pi, 0.0, 2 * math.pi, unit="rad", lo_open=True)
    theta_e: float = ranged(math.pi, 0.0, 2 * math.pi, unit="rad", lo_open=True)
    psi_e: float = ranged(math.pi, 0.0, 2 * math.pi, unit="rad", lo_open=True)
    u_e: float = ranged(2.5, 0.0, 10.0, unit="m/s", lo_open=True)

    def as_tuple(self) -> tuple[float, ...]:
        """The ten maxima in observation order."""
        return tuple(getattr(self, f.name) for f in fields(self))


@dataclass(frozen=True)
class PathConfig:
    """Random paths of the ``path`` task and where the vehicle starts (:mod:`auvpf.tasks.paths`)."""

    generator: str = "part2"
    """A registered path generator: ``"part2"`` (Algorithm 1), ``"part2_rotated"``,
    ``"multileg"`` or a path family (:mod:`auvpf.tasks.families`)."""
    legs: tuple[int, int] = ranged((3, 8), 1, 1000)
    """multileg: range of the number of legs (waypoints after P0)."""
    leg_length: tuple[float, float] = ranged((50.0, 250.0), 0.0, 10_000.0, unit="m")
    """multileg: range of a leg's length [m]."""
    turn_max_deg: float = ranged(150.0, 0.0, 180.0, unit="deg")
    """multileg: largest course change between two legs [deg]."""
    climb_max_deg: float = ranged(25.0, 0.0, 90.0, unit="deg", hi_open=True)
    """multileg: largest climb or dive angle of a leg [deg]."""
    depth: tuple[float, float] = ranged((10.0, 100.0), 0.0, MAX_DEPTH, unit="m")
    """multileg: band of waypoint depths [m]."""
    start_offset: tuple[float, float] = ranged((0.0, 0.0), 0.0, 1000.0, unit="m")
    """Largest horizontal (in a random direction) and vertical (up or down) displacement
    of the start from P0 [m], so that recovery onto the path is learned; 0 = start at P0."""
    start_heading: str = "drawn"
    """``"drawn"``: the start heading and pitch are drawn as in Table 2 (the suites' start);
    ``"path"``: the vehicle points along the first leg with θ = 0 (a path file's start)."""

    def __post_init__(self) -> None:
        check_ranges(self, "task config", "paths")
        for name in ("legs", "leg_length", "depth"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ConfigError(f"task config: paths.{name} = {(lo, hi)!r} must be min <= max")
        if self.leg_length[1] <= 0:
            raise ConfigError(f"task config: paths.leg_length = {self.leg_length!r} must be > 0")
        if self.start_heading not in START_HEADINGS:
            raise ConfigError(
                f"task config: paths.start_heading = {self.start_heading!r} "
                f"(known: {', '.join(START_HEADINGS)})"
            )


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines an episode apart from the vehicle."""

    dt: float = ranged(
        0.1, *DT_RANGE, unit="s", why="a control step; the paper's is 0.1 s, Table 1"
    )
    """Control and integration step Δt [s] (Table 1)."""
    substeps: int = ranged(1, 1, 100)
    """RK4 sub-steps per control step."""
    max_steps: int = ranged(3500, 1, MAX_EPISODE_STEPS)
    """Step limit of an episode, T_end / Δt (truncation, eq. 17); 3,500 = 350 s."""
    lookahead: float = ranged(4.0, 0.0, 1000.0, unit="m", lo_open=True)
    """LOS lookahead distance Δ [m] (Table 1)."""
    switch_radius: float = ranged(5.0, 0.0, 1000.0, unit="m", lo_open=True)
    """Waypoint switching radius R_T [m] (Table 1)."""
    along_track_switching: bool = False
    """Also switch when the along-track position passes the segment's end (docs/model.md)."""
    waypoint_switching: str = "sphere"
    """``"sphere"``: eqs. 6-7 (a waypoint is passed within ``switch_radius`` of it).
    ``"passing"``: an intermediate waypoint is also passed when the along-track position
    passes its leg's end; the last waypoint only within ``switch_radius`` (eq. 17 is
    unchanged), and on the last leg the LOS point is held at it, so that a vehicle that
    passes it outside the sphere turns back (docs/model.md, *Switching*). A controller
    field."""
    filter_time_constant: float = ranged(0.2, 0.0, 100.0, unit="s")
    """First-order action filter time constant T_f [s] (eq. 13); 0 disables it."""
    filter_surge: bool = False
    """Filter τ_u as well as τ_q and τ_r."""
    reward: RewardWeights = field(default_factory=RewardWeights)
    """Reward weights (eqs. 14-15)."""
    obs_max: ObservationScale = field(default_factory=ObservationScale)
    """Observation maxima (eq. 11)."""
    current: tuple[float, float, float] = ranged(
        (0.0, 0.0, 0.0), -MAX_CURRENT_HORIZONTAL, MAX_CURRENT_HORIZONTAL, unit="m/s"
    )
    """Constant ocean current in the earth frame [V_x, V_y, V_z] [m/s]."""
    pitch_range: float = ranged(math.pi / 12, 0.0, math.pi / 2, unit="rad", hi_open=True)
    """Half-width of the random initial and target pitch, Table 2 [rad] (15°)."""
    speed_range: tuple[float, float] = ranged((0.0, 1.0), *START_SPEED_RANGE, unit="m/s")
    """Range of the random initial surge speed, Table 2 [m/s]."""
    desired_speed_range: tuple[float, float] = ranged((1.0, 1.5), *DESIRED_SPEED_RANGE, unit="m/s")
    """Range of the random desired surge speed, Table 2 [m/s]."""
    observation: str = "paper"
    """Observation variant (:mod:`auvpf.tasks.observations`): ``"paper"`` (eq. 8),
    ``"invariant"`` or ``"invariant_tau"``."""
    theta_d_max: float = ranged(math.pi / 2, 0.0, math.pi / 2, unit="rad", lo_open=True)
    """Saturation of the LOS desired pitch |θ_d| [rad]; π/2 (the default) never binds."""
    guidance: str = "los"
    """Guidance law: ``"los"`` (eqs. 4-5, the paper), ``"ilos"`` (integral LOS: the
    heading and pitch are aimed at the cross- and vertical-track errors plus σ times
    their integrals) or ``"alos"`` (adaptive LOS: estimated crab angles β̂, α̂ are
    added); docs/model.md, *Integral and adaptive LOS*."""
    guidance_gain: float = ranged(0.0, 0.0, 10.0)
    """ILOS integral gain σ [1] or ALOS adaptation gain γ [1/(m s)]; unused by ``los``."""
    residual: float = ranged(0.0, 0.0, 2.0, unit="action units", why="0 = off")
    """Residual control: 0 (the default) = the action is the torques (eq. 12); r > 0 = the
    action is a correction of at most ±r (action units, so the torque range's fraction
    r/2) added to the action of the LOS + PID with its tuned gains under this config's
    guidance, the sum clipped to [-1, 1]; docs/model.md, *Residual control*."""
    residual_surge: float | None = ranged(None, 0.0, 2.0, unit="action units")
    """Residual control's bound on the surge channel (τ_u) alone [action units]: ``None``
    (the default) = ``residual``, the bound of all three channels. Only with ``residual``
    > 0. A wider surge bound lets the correction change the speed, which sets the error
    of a turn at the torque limits (docs/model.md, *Residual control*)."""
    residual_gate: float | None = ranged(None, 0.0, 1.0, why="the straight-leg floor γ, or unset")
    """Residual control's straight-leg gate: ``None`` (the default) = the bound holds
    everywhere; γ in [0, 1] = the bound is multiplied by ``γ + (1 - γ) ρ``, with the turn
    demand ρ in [0, 1] (``turn_angle`` χ_0 and ``turn_preview`` D, as in *Slowing for
    turns*) on the errors the controller sees, so that the correction fades to γ times its
    bound on a straight leg flown on the path and opens fully in a turn or when far off it
    (docs/model.md, *Residual control*). Only with ``residual`` > 0."""
    turn_speed: float | None = ranged(
        None, 0.0, 1.0, lo_open=True, why="a fraction of u_d, or unset"
    )
    """Slowing for turns: ``None`` (the default) = the controller is given the episode's
    desired speed u_d throughout; f in (0, 1] = it is given u_d (1 - (1 - f) ρ), where the
    turn demand ρ in [0, 1] grows with the guidance errors and, within ``turn_preview``
    of a waypoint, with the turn there (docs/model.md, *Slowing for turns*). The speed
    error u_e of the observation, the reward and the base PID is then relative to it."""
    turn_angle: float = ranged(1.0, 0.0, math.pi, unit="rad", lo_open=True)
    """χ_0 [rad]: the heading or pitch error (or the turn angle at the next waypoint) at
    which the turn demand ρ is full (1); only with ``turn_speed``."""
    turn_preview: float = ranged(0.0, 0.0, 1000.0, unit="m")
    """D [m]: how far before the active leg's end the next turn's demand ramps in (0 =
    the demand reads the guidance errors alone); only with ``turn_speed``."""
    paths: PathConfig = field(default_factory=PathConfig)
    """Random paths of the ``path`` task and the start displacement."""
    max_pitch: float = ranged(
        math.radians(85.0), 0.0, math.pi / 2, unit="rad", lo_open=True, hi_open=True
    )
    """A pitch |θ| beyond this ends the episode as a failure [rad] (the Euler-angle
    kinematics are singular at ±90°); so does any non-finite state."""
    failure_penalty: float = ranged(10_000.0, 0.0, 1e9)
    """Subtracted from the reward of the step that fails, so that ending an episode by
    failing is never better for a learner than going on (≈ the worst reward for ever,
    105 / (1 − γ) at γ = 0.99)."""
    terminate_at_surface: bool = False
    """End the episode as a failure ("surfaced") when the vehicle reaches z < 0. Off in
    the paper's configuration (its simulator has no sea surface); docs/model.md."""
    floor_depth: float = ranged(0.0, 0.0, MAX_DEPTH, unit="m", why="0 = no floor")
    """End the episode as a failure ("floor") when z exceeds this depth [m]; 0 = no floor."""
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    """Disturbance models (:mod:`auvpf.tasks.disturbances`); all off by default."""
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    """Spheres, vertical cylinders, a seabed and the safety radius of a collision
    (:mod:`auvpf.tasks.obstacles`, docs/obstacles.md); none by default."""
    sonar: SonarConfig = field(default_factory=SonarConfig)
    """The forward-looking sonar of the sonar observation variants (:mod:`auvpf.tasks.sonar`):
    field of view, range, ray grid, noise. A controller field."""
    plugins: tuple[str, ...] = ()
    """Python modules to import before the config is checked: modules that register
    observation variants or path generators (docs/extending.md). They are part of the
    config, so every process that builds it imports them: a run's child processes and
    sweep workers (from the run's config.json) and every evaluation of its policies (from
    the policy's task config)."""

    def __post_init__(self) -> None:
        import_plugins(self.plugins, "task config")
        check_ranges(self, "task config")
        check_ranges(self.reward, "task config", "reward")
        check_ranges(self.obs_max, "task config", "obs_max")
        # the rules that tie fields together, after every field's own range
        if self.waypoint_switching not in SWITCHING_RULES:
            raise ConfigError(
                f"task config: waypoint_switching = {self.waypoint_switching!r} must be one of "
                f"{', '.join(SWITCHING_RULES)}"
            )
        if self.waypoint_switching == "passing" and self.along_track_switching:
            raise ConfigError(
                "task config: waypoint_switching = 'passing' and along_track_switching = True "
                "contradict each other on the last waypoint (use one)"
            )
        check_current(self.current)
        for name in ("speed_range", "desired_speed_range"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ConfigError(f"task config: {name} = {(lo, hi)!r} must have min <= max")
        if not self.pitch_range < self.max_pitch:
            raise ConfigError(
                f"task config: pitch_range = {self.pitch_range!r} rad must be in "
                f"[0, max_pitch = {self.max_pitch:.4g}) rad"
            )
        if self.guidance not in GUIDANCE_LAWS:
            raise ConfigError(
                f"task config: guidance = {self.guidance!r} (known: {', '.join(GUIDANCE_LAWS)})"
            )
        if self.guidance != "los" and self.guidance_gain == 0:
            raise ConfigError(
                f"task config: guidance = {self.guidance!r} needs guidance_gain > 0 "
                "(0 would be plain LOS)"
            )
        if self.residual_surge is not None and self.residual == 0:
            raise ConfigError(
                f"task config: residual_surge = {self.residual_surge!r} needs residual > 0 "
                "(it bounds a residual correction)"
            )
        if self.residual_gate is not None and self.residual == 0:
            raise ConfigError(
                f"task config: residual_gate = {self.residual_gate!r} needs residual > 0 "
                "(it gates a residual correction)"
            )
        a, d = self.turn_angle, self.turn_preview
        if self.turn_speed is None and self.residual_gate is None and (a != 1.0 or d != 0.0):
            name, v = ("turn_angle", a) if a != 1.0 else ("turn_preview", d)
            raise ConfigError(
                f"task config: {name} = {v!r} needs turn_speed or residual_gate (it shapes "
                "the turn demand of the speed schedule or of the residual's gate)"
            )
        if not isinstance(self.terminate_at_surface, bool):
            raise ConfigError(
                f"task config: terminate_at_surface = {self.terminate_at_surface!r} "
                "must be true or false"
            )
        if not isinstance(self.disturbance, DisturbanceConfig):
            raise ConfigError(
                f"task config: disturbance = {self.disturbance!r} must be a DisturbanceConfig"
            )
        self.disturbance.check()
        if not isinstance(self.obstacles, ObstacleConfig):
            raise ConfigError(f"task config: obstacles = {self.obstacles!r} must be a table")
        self.obstacles.check()
        if not isinstance(self.sonar, SonarConfig):
            raise ConfigError(f"task config: sonar = {self.sonar!r} must be a table")
        self.sonar.check(SONAR_VARIANTS.get(self.observation))
        from auvpf.tasks.observations import OBSERVATIONS
        from auvpf.tasks.paths import PATH_GENERATORS

        if self.observation not in OBSERVATIONS:
            raise ConfigError(
                f"task config: observation = {self.observation!r} "
                f"(known: {', '.join(sorted(OBSERVATIONS))})"
            )
        if self.paths.generator not in PATH_GENERATORS:
            raise ConfigError(
                f"task config: paths.generator = {self.paths.generator!r} "
                f"(known: {', '.join(sorted(PATH_GENERATORS))})"
            )

    @property
    def filter_alpha(self) -> float:
        """α = Δt / (T_f + Δt) of eq. (13)."""
        return self.dt / (self.filter_time_constant + self.dt)

    def replace(self, **changes: Any) -> TaskConfig:
        """A copy with some fields changed; a nested table (``obs_max``, ``reward``,
        ``paths``, ``disturbance``) may be given as a mapping (as a saved policy's task
        config holds it), which is parsed like a config file's table."""
        from collections.abc import Mapping

        for name, value in changes.items():
            current = getattr(self, name, None)
            if isinstance(value, Mapping) and dataclasses.is_dataclass(current):
                changes[name] = dataclass_from_mapping(
                    type(current), value, "task config", table=name
                )
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON-ready)."""
        return dataclasses.asdict(self)


def import_plugins(modules: Any, where: str) -> None:
    """Import the modules of ``task.plugins`` (``TaskConfig.plugins``); ConfigError naming
    ``where``, the field and the module when one cannot be imported."""
    import importlib

    if isinstance(modules, str) or not all(isinstance(m, str) for m in modules):
        raise ConfigError(f"{where}: plugins = {modules!r} must be a list of module names")
    for module in modules:
        try:
            importlib.import_module(module)
        except Exception as exc:  # an ImportError, or the plugin's own failure
            raise ConfigError(
                f"{where}: plugins = {list(modules)!r}: module {module!r} cannot be imported "
                f"({type(exc).__name__}: {exc})"
            ) from None


def from_mapping(data: Any, where: str = "task config", table: str = "") -> TaskConfig:
    """Build a :class:`TaskConfig` from a (possibly nested) mapping, refusing unknown keys.

    The nested tables ``reward``, ``obs_max``, ``paths`` and ``disturbance.<model>`` are
    parsed by :func:`auvpf.mapping.dataclass_from_mapping` like the top level; an
    error names ``where`` and the dotted key (``reward.k4``, or ``task.reward.k4`` with
    ``table="task"``), and a value outside its field's range names the range."""
    return dataclass_from_mapping(TaskConfig, data, where, table=table)
