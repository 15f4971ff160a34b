"""Tracker settings: :class:`TrackerConfig` (validated values), :class:`TrackerConfigError`, and
the values of each profile (:func:`make_config`; DESIGN "Profiles"). Which parts a profile
composes is :mod:`.profiles`'.

Tracker profiles: a :class:`TrackerConfig` (validated values) and a function per profile that
picks the parts (DESIGN "Profiles").

* ``seed``: the thesis (3.3, 4.5): fixed chest and shoulders from the subject's body config,
  particles around the start pose, 50 particles a filter, Gaussian motion noise 0.2 rad, 27 cm
  bones, 5 cm cylinders, likelihood = normalised inner-point counts, a minimum inner-point count
  for a missing joint, elbow limits elevation [-90, 90] deg and azimuth [-90, 60] deg.
* ``default``: our best tracker (issue 6, :mod:`.default_tracker`): the torso estimated every
  frame (no body config, no start pose), bone lengths measured, arms found from the data,
  elbow and wrist chosen together, the two arms kept apart, recovery after a loss.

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

from .kinematics import ELBOW_LIMITS, WRIST_LIMITS, JointLimits
from .motion import BOUNDARIES
from .particle_filter import RESAMPLERS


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
    # -- the default profile's parts only (the seed ignores these; default_tracker.py) ---------
    body_prior: bool = False  # use the given body config as a fixed torso instead of estimating it
    min_wrist_points: int = 15  # fewer forearm points (not counting its upper arm's): wrist missing
    proposals: int = 12  # data-driven hypotheses per bone and frame (cloud points a bone length away)
    global_step_deg: float = 10.0  # spacing of the global search over directions (elbow; wrist 1.5x)
    lost_frames: int = 2  # frames an arm is missing before the global search joins in
    top_elbows: int = 3  # elbows that each root a wrist search (the joint elbow+wrist choice)
    distinct_rad: float = 0.12  # those elbows at least this far apart
    wrist_particles: int = 12  # wrist hypotheses from the motion model for the best elbow (half for the others)
    wrist_weight: float = 1.0  # forearm points against upper-arm points in the joint choice
    refine_rounds: int = 1  # joint refinement of elbow and wrist: rounds of
    refine_samples: int = 10  # ... this many perturbations of
    refine_sigmas: tuple[float, ...] = (0.08, 0.04, 0.02)  # ... these sizes (rad), one per round
    max_flexion_deg: float = 140.0  # the forearm at most this far from the upper arm's direction
    own_exclusion: float = 1.3  # a forearm does not count points within this many upper-arm radii of its upper arm
    bins: int = 3  # inner points counted in this many bins along a bone (for empty_penalty)
    empty_penalty: float = 0.0  # a hypothesis loses this share of its points per empty share of bins
    exclusion: bool = True  # the second arm counts only points the first did not claim
    torso_claim: bool = True  # ... and neither arm the points of the trunk box and the head
    torso_margin: float = 0.01  # the trunk box: the measured trunk plus this a side (m)
    trunk_top: float = 0.06  # ... its top this far above the shoulder joints (the shoulders' tops) (m)
    claim_radius: float = 0.8  # ... the points within this many radii of the first arm's bones
    resolve_order: bool = True  # arms close together: both orders tried, the better pair kept
    resolve_margin: float = 0.1  # ... the other order only when it explains this share more
    overlap_penalty: float = 1.0  # a forearm interpenetrating the other loses up to this share
    prior_floor: float = 0.7  # the motion prior: far from the track a hypothesis keeps this share of its score
    prior_sigma: float = 0.35  # ... falling with the angle from the track like a Gaussian of this (rad per 0.2 s)
    sharpness: float = 4.0  # hypotheses' weights for the next frame: (score / best) ** sharpness
    max_angular_speed: float = 12.0  # rad/s, the bones' velocity estimate is clipped to this
    measure_radius: bool = True  # the cylinders' radii from the limb points' distances to the tracked axes
    radius_pad: float = 0.008  # cylinder radius = the measured limb radius plus this (m)
    bone_calibration_s: float = 6.0  # bone lengths and radii frozen once measured, at the latest after this
    radius_fits: int = 20  # cross-section circles fitted before the radii are frozen
    horizon_s: float = 0.3  # TrackResult.predicted: this far ahead (s)
    torso_sigma: float = 0.03  # position sigma reported for the torso joints (m)
    min_joint_sigma: float = 0.02  # and at least this for the arm joints (m)
    # unsure (issue 11): the torso when its fit's confidence is below this, or its chest jumped
    # more than ``unsure_jump`` (m) or its yaw more than ``unsure_turn_deg`` from the track's
    # prediction (then every joint); an arm's joints in its first frame held again after a loss,
    # or with fewer than ``unsure_points`` times the minimum inner points; an unsure joint's
    # sigma is at least ``unsure_sigma`` (m), which widens its envelope
    unsure_confidence: float = 0.5
    unsure_jump: float = 0.12
    unsure_turn_deg: float = 30.0
    unsure_points: float = 1.5
    unsure_sigma: float = 0.10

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

        if self.profile not in CONFIGS:
            fail("profile", f"one of {sorted(CONFIGS)}")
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
        for key in ("body_prior", "exclusion", "torso_claim", "measure_radius", "resolve_order"):
            if not isinstance(getattr(self, key), bool):
                fail(key, "true or false")
        for key in ("min_wrist_points", "proposals", "lost_frames", "wrist_particles", "refine_rounds", "radius_fits"):
            integer(key, 0)
        for key in ("top_elbows", "refine_samples", "bins"):
            integer(key, 1)
        number("global_step_deg", 1.0, 90.0)
        number("distinct_rad", 0.0, math.pi)
        number("wrist_weight", 0.0)
        sig = vector("refine_sigmas", len(tuple(self.refine_sigmas)) if isinstance(self.refine_sigmas, (tuple, list)) else -1)
        if not all(0 < x <= math.pi for x in sig):
            fail("refine_sigmas", "numbers in (0, pi]")
        number("max_flexion_deg", 0.0, 180.0, strict_lo=True)
        number("empty_penalty", 0.0, 1.0)
        number("claim_radius", 0.0, 5.0)
        number("own_exclusion", 0.0, 5.0)
        number("torso_margin", -0.1, 0.1)
        number("trunk_top", -0.2, 0.2)
        number("overlap_penalty", 0.0, 1.0)
        number("sharpness", 0.0)
        number("prior_floor", 0.0, 1.0)
        number("resolve_margin", 0.0, 1.0)
        number("prior_sigma", 0.0, math.pi, strict_lo=True)
        number("max_angular_speed", 0.0, strict_lo=True)
        number("bone_calibration_s", 0.0)
        number("radius_pad", -0.05, 0.1)
        number("horizon_s", 0.0, 10.0)
        number("torso_sigma", 0.0)
        number("min_joint_sigma", 0.0)
        number("unsure_confidence", 0.0, 1.0)
        number("unsure_jump", 0.0, strict_lo=True)
        number("unsure_turn_deg", 0.0, 180.0, strict_lo=True)
        number("unsure_points", 0.0)
        number("unsure_sigma", 0.0, 1.0)

    @property
    def elbow(self) -> JointLimits:
        """The elbow limits as :class:`.kinematics.JointLimits`."""
        return JointLimits(*self.elbow_limits)

    @property
    def wrist(self) -> JointLimits:
        """The wrist limits as :class:`.kinematics.JointLimits`."""
        return JointLimits(*self.wrist_limits)

    def replace(self, **changes: Any) -> "TrackerConfig":
        """A copy with ``changes`` (validated); unknown keys raise :class:`TrackerConfigError`."""
        _check_keys(changes)
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """Every field as plain data (tuples stay tuples)."""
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


#: The default profile's values that differ from the seed's (default_tracker.py explains them).
#: Bone lengths and radius are only the fallbacks until the torso estimator measures them.
DEFAULT_VALUES: dict[str, Any] = {
    "particles": 24,  # elbow hypotheses from the motion model per arm and frame
    "upper_arm": 0.29,
    "forearm": 0.265,
    "min_inner_points": 20,
    # The human range of motion, not the thesis's limits (issue 11). Standard tables (American
    # Academy of Orthopaedic Surgeons, *Joint Motion: Method of Measuring and Recording*, 1965;
    # Norkin & White, *Measurement of Joint Motion*, 5th ed. 2016): shoulder flexion 0-180 deg,
    # abduction 0-180 deg, extension 0-60 deg, horizontal adduction up to ~135 deg from 90 deg of
    # abduction; elbow flexion 0-150 deg. So the upper arm may point anywhere from straight down
    # to straight up (elevation -90..90), from behind the back (the torso box keeps it out of
    # the body; action 2) round to 60 deg across the chest; the forearm anywhere the elbow's
    # flexion (``max_flexion_deg``) allows.
    "elbow_limits": _limits(JointLimits.from_degrees((-90.0, 90.0), (-180.0, 60.0))),
    "wrist_limits": _limits(JointLimits.from_degrees((-90.0, 90.0), (-180.0, 180.0))),
    "max_flexion_deg": 150.0,
    # A forearm leaves out exactly its upper arm's cylinder: the two bones' points counted once
    # (their union). A wider exclusion (1.3 radii) penalised the human range's folded forearm
    # (elbow flexion 130-150 deg, the hand waving at the shoulder: the fold's own surface near
    # the elbow lay in the upper arm's margin, and a half-folded arm scored more, issue 11).
    "own_exclusion": 1.0,
}


def default_config(**overrides: Any) -> TrackerConfig:
    """Our best tracker's values (:data:`DEFAULT_VALUES` over the seed's), with ``overrides``."""
    _check_keys(overrides)
    return TrackerConfig(**{"profile": "default", **DEFAULT_VALUES, **overrides})


CONFIGS: dict[str, Callable[..., TrackerConfig]] = {"seed": seed_config, "default": default_config}


def make_config(profile: str = "seed", **overrides: Any) -> TrackerConfig:
    """The values of ``profile`` with ``overrides``; raises :class:`TrackerConfigError`."""
    if profile not in CONFIGS:
        raise TrackerConfigError(f"tracker config: key 'profile' must be one of {sorted(CONFIGS)}, got {profile!r}")
    return CONFIGS[profile](**overrides)


def needs_body(config: TrackerConfig) -> bool:
    """Whether the config's tracker takes the hand-measured body config (and starts where it was
    measured): the seed always, the default only with ``body_prior``."""
    return config.profile == "seed" or bool(config.body_prior)
