"""Tracker profiles: a :class:`TrackerConfig` (validated values) and a function per profile that
picks the parts (DESIGN "Profiles").

* ``seed``: the thesis (3.3, 4.5): fixed chest and shoulders from the subject's body config,
  particles around the start pose, 50 particles a filter, Gaussian motion noise 0.2 rad, 27 cm
  bones, 5 cm cylinders, likelihood = normalised inner-point counts, a minimum inner-point count
  for a missing joint, elbow limits elevation [-90, 90] deg and azimuth [-90, 60] deg.
* ``default``: our best tracker; for now the same parts as ``seed`` (a later issue improves it).

What the thesis leaves open, and the seed's choice: the minimum inner-point count (20), the
wrist limits ("analogous": elevation [-90, 90], azimuth [-90, 120] deg), how the start pose is
spread (uniform +-0.3 rad around upper arm 20 deg forward of sideways, forearm at 90 deg to it),
the resampling scheme (systematic, every frame) and the limits' handling (reflection).
``torso_exclusion``: no arm bone may cross the torso box. On in the seed: thesis 3.3.3 says the
arm cylinders were kept out of the torso "by proper kinematic restrictions", which the angle
limits alone cannot do with fixed shoulders (without it, on the synthetic 5six dataset, 50
particles / 0.2 rad: accuracy@10cm 0.456; with it 0.649; bench/table_4_2.py).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Callable, Mapping

from .body_config import BodyConfig
from .kinematics import ELBOW_LIMITS, WRIST_LIMITS, Constraint, JointLimits, KinematicTree, TorsoExclusion
from .likelihood import InnerPointCount
from .motion import BOUNDARIES, GaussianNoise
from .particle_filter import RESAMPLERS
from .shapes import torso_box
from .tracker import ArmTracker, StartPoseInit, TrackerParts


class TrackerConfigError(ValueError):
    """A tracker setting is missing, unknown or out of range; the message names the key."""


def _limits(lim: JointLimits) -> tuple[float, float, float, float]:
    return (lim.el_min, lim.el_max, lim.az_min, lim.az_max)


START_FORWARD = math.radians(20.0)  # the start pose's upper arms, forward of straight sideways


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker settings (radians, metres). Build one with :func:`make_config` (a profile's
    values plus overrides) or :meth:`from_params` (a ``tracker:`` params block)."""

    profile: str = "seed"
    particles: int = 50  # per filter (thesis 4.5: 50)
    sigma_el: float = 0.2  # motion noise, rad (thesis eq. 3.5-3.6, 4.5: 0.2)
    sigma_az: float = 0.2
    upper_arm: float = 0.27  # bone lengths, m (thesis 3.3.1.1)
    forearm: float = 0.27
    radius: float = 0.05  # arm cylinders, m (thesis 3.3.1.2)
    min_inner_points: int = 20  # fewer inner points at the best particle: joint missing
    # (el_min, el_max, az_min, az_max), arm frame of tracker.kinematics
    elbow_limits: tuple[float, float, float, float] = field(default_factory=lambda: _limits(ELBOW_LIMITS))
    wrist_limits: tuple[float, float, float, float] = field(default_factory=lambda: _limits(WRIST_LIMITS))
    start_elbow: tuple[float, float] = (0.0, -math.pi / 2 + START_FORWARD)  # (el, az)
    start_wrist: tuple[float, float] = (0.0, START_FORWARD)  # 90 deg inwards of the upper arm
    init_spread: float = 0.3  # half-width of the uniform start box, rad
    resampling: str = "systematic"
    boundary: str = "reflect"
    grid_cell: float = 0.1  # the observation model's point grid, m
    torso_exclusion: bool = True  # bones may not cross the torso box (thesis 3.3.3)
    torso_depth: float = 0.24  # shape model, m
    torso_height: float = 0.55
    head_radius: float = 0.11
    seed: int = 0

    def __post_init__(self) -> None:
        self._validate()

    # -- validation --------------------------------------------------------------------------
    def _validate(self) -> None:
        def fail(key: str, expected: str) -> None:
            raise TrackerConfigError(f"tracker config: key {key!r} must be {expected}, got {getattr(self, key)!r}")

        def number(key: str, lo: float | None = None, hi: float | None = None, strict_lo: bool = False) -> float:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                fail(key, "a finite number")
            if lo is not None and (v <= lo if strict_lo else v < lo):
                fail(key, f"{'>' if strict_lo else '>='} {lo}")
            if hi is not None and v > hi:
                fail(key, f"<= {hi}")
            return float(v)

        def integer(key: str, lo: int) -> None:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                fail(key, f"an integer >= {lo}")

        def vector(key: str, n: int) -> tuple[float, ...]:
            v = getattr(self, key)
            try:
                t = tuple(v)
            except TypeError:
                fail(key, f"{n} numbers")
            if len(t) != n or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                                      for x in t):
                fail(key, f"{n} finite numbers")
            object.__setattr__(self, key, tuple(float(x) for x in t))
            return t

        if self.profile not in PARTS:
            fail("profile", f"one of {sorted(PARTS)}")
        integer("particles", 1)
        number("sigma_el", 0.0)
        number("sigma_az", 0.0)
        number("upper_arm", 0.0, 1.0, strict_lo=True)
        number("forearm", 0.0, 1.0, strict_lo=True)
        number("radius", 0.0, 0.5, strict_lo=True)
        integer("min_inner_points", 0)
        for key in ("elbow_limits", "wrist_limits"):
            el0, el1, az0, az1 = vector(key, 4)
            if not (-math.pi / 2 - 1e-9 <= el0 <= el1 <= math.pi / 2 + 1e-9):
                fail(key, "(el_min, el_max, az_min, az_max) with -pi/2 <= el_min <= el_max <= pi/2")
            if not (-math.pi - 1e-9 <= az0 <= az1 <= math.pi + 1e-9):
                fail(key, "(el_min, el_max, az_min, az_max) with -pi <= az_min <= az_max <= pi")
        for key, lim in (("start_elbow", self.elbow), ("start_wrist", self.wrist)):
            a = vector(key, 2)
            if not bool(lim.contains(a, tol=1e-9)):
                fail(key, "(el, az) inside the joint's limits")
        number("init_spread", 0.0, math.pi)
        if self.resampling not in RESAMPLERS:
            fail("resampling", f"one of {sorted(RESAMPLERS)}")
        if self.boundary not in BOUNDARIES:
            fail("boundary", f"one of {list(BOUNDARIES)}")
        number("grid_cell", 0.0, 10.0, strict_lo=True)
        if not isinstance(self.torso_exclusion, bool):
            fail("torso_exclusion", "true or false")
        number("torso_depth", 0.0, strict_lo=True)
        number("torso_height", 0.0, strict_lo=True)
        number("head_radius", 0.0, strict_lo=True)
        integer("seed", 0)

    @property
    def elbow(self) -> JointLimits:
        return JointLimits(*self.elbow_limits)

    @property
    def wrist(self) -> JointLimits:
        return JointLimits(*self.wrist_limits)

    def replace(self, **changes: Any) -> "TrackerConfig":
        """A copy with ``changes`` (validated); unknown keys raise :class:`TrackerConfigError`."""
        _check_keys(changes)
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_params(params: Mapping[str, Any]) -> "TrackerConfig":
        """From a ``tracker:`` params block: ``profile`` picks the base values, every other key
        overrides one field; ``motion_noise`` sets both sigmas. Raises
        :class:`TrackerConfigError` naming an unknown or invalid key."""
        if not isinstance(params, Mapping):
            raise TrackerConfigError(f"tracker config: expected a mapping, got {type(params).__name__}")
        p = dict(params)
        profile = p.pop("profile", "seed")
        if "motion_noise" in p:
            noise = p.pop("motion_noise")
            p.setdefault("sigma_el", noise)
            p.setdefault("sigma_az", noise)
        return make_config(profile, **p)


_FIELDS = frozenset(f.name for f in fields(TrackerConfig))


def _check_keys(changes: Mapping[str, Any]) -> None:
    for k in changes:
        if k not in _FIELDS:
            raise TrackerConfigError(f"tracker config: unknown key {k!r} (known: {', '.join(sorted(_FIELDS))})")


# -- profiles: the values ---------------------------------------------------------------------

def seed_config(**overrides: Any) -> TrackerConfig:
    """The thesis's values (module docstring), with ``overrides``."""
    _check_keys(overrides)
    return TrackerConfig(**{"profile": "seed", **overrides})


def default_config(**overrides: Any) -> TrackerConfig:
    """Our best tracker's values: for now the seed's."""
    _check_keys(overrides)
    return TrackerConfig(**{"profile": "default", **overrides})


CONFIGS: dict[str, Callable[..., TrackerConfig]] = {"seed": seed_config, "default": default_config}


def make_config(profile: str = "seed", **overrides: Any) -> TrackerConfig:
    """The values of ``profile`` with ``overrides``; raises :class:`TrackerConfigError`."""
    if profile not in CONFIGS:
        raise TrackerConfigError(f"tracker config: key 'profile' must be one of {sorted(CONFIGS)}, got {profile!r}")
    return CONFIGS[profile](**overrides)


# -- profiles: the parts ----------------------------------------------------------------------

def seed_parts(config: TrackerConfig, body: BodyConfig) -> TrackerParts:
    """Thesis 3.3: the body frame is the workcell's (the person faces +X), inner-point counts,
    Gaussian random-walk motion, start-pose initialisation."""
    motion = GaussianNoise(config.sigma_el, config.sigma_az, boundary=config.boundary)
    return TrackerParts(
        kinematics=KinematicTree(body, config.upper_arm, config.forearm),
        observation=InnerPointCount(config.radius, grid=True, cell=config.grid_cell),
        elbow_motion=motion,
        wrist_motion=motion,
        resampler=RESAMPLERS[config.resampling],
        elbow_limits=config.elbow,
        wrist_limits=config.wrist,
        initialiser=StartPoseInit(config.start_elbow, config.start_wrist, config.init_spread),
        constraint=torso_constraint(config, body) if config.torso_exclusion else Constraint(),
    )


def torso_constraint(config: TrackerConfig, body: BodyConfig) -> TorsoExclusion:
    """The torso box of the shape model, one arm radius narrower a side (the shoulder joints sit
    about that far inside the body's outline, so arms hanging by the sides stay feasible)."""
    return TorsoExclusion(torso_box(body, config.torso_depth, config.torso_height, margin=-config.radius))


def default_parts(config: TrackerConfig, body: BodyConfig) -> TrackerParts:
    """Our best tracker's parts: for now the seed's."""
    return seed_parts(config, body)


PARTS: dict[str, Callable[[TrackerConfig, BodyConfig], TrackerParts]] = {"seed": seed_parts, "default": default_parts}


def build_tracker(body: BodyConfig, config: TrackerConfig | str = "seed", **overrides: Any) -> ArmTracker:
    """An :class:`ArmTracker` for ``body`` from a config (or a profile name plus overrides)."""
    if isinstance(config, str):
        config = make_config(config, **overrides)
    elif overrides:
        config = config.replace(**overrides)
    return ArmTracker(body, config, PARTS[config.profile](config, body))
