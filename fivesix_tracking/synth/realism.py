"""The realism level of the synthetic workcell: every Kinect v2 effect's parameters in one place.

``clean`` is the renderer as it was before issue 12 (every effect off, bit for bit the same
output); ``thesis`` is the level the thesis's recordings describe (sections 3.1-3.2: four
Kinects on one PC that managed under 20 fps, a 0.3 s sync tolerance, "the same part of the
body appears in different positions" across the four clouds of one instant, Fig. 3.21; noisy,
holed clouds, Figs. 3.9-3.21) plus the published Kinect v2 behaviour each field cites.

Each effect is off when its amplitude/probability is 0 (or its flag False); the sensor, timing,
colour and clutter code read only this dataclass. Numbers marked "chosen" are this model's
choice within what the cited source shows (the source gives a range or a picture, not a value).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace


class RealismError(ValueError):
    """An unknown realism level name."""


@dataclass(frozen=True)
class Realism:
    name: str = "clean"

    # -- depth -----------------------------------------------------------------------------
    #: lateral (silhouette) noise: s.d. of the edge position in pixels. Fankhauser et al. 2015
    #: ("Kinect v2 for mobile robot navigation: evaluation and modeling", ICAR) measure the
    #: lateral noise of the Kinect v2 at about 1.6 px, nearly independent of distance.
    lateral_sd_px: float = 0.0
    #: spatial correlation of the depth noise: kinect2_bridge runs libfreenect2's bilateral
    #: filter (on by default) over every depth frame, so the published noise is correlated over
    #: a 3x3 neighbourhood. The raw (pre-filter) noise is ``bilateral_gain`` times the model's
    #: published sigma, so after the filter the per-pixel sigma stays the calibrated one
    #: (about 1.3 mm at 1 m head-on, sensor.DepthModel). 0 = white noise, no filter.
    bilateral_gain: float = 0.0
    bilateral_range_mm: float = 12.0
    #: distance-dependent "wiggling" error: ``a sin(2 pi z / period + phase_cam)``. Fürsattel et al.
    #: 2016 ("A comparative error analysis of current time-of-flight sensors", IEEE TCI) measure
    #: the Kinect v2's distance error within a few mm over 0.5-4.5 m; chosen 3 mm, period 1.2 m.
    wiggle_mm: float = 0.0
    wiggle_period_m: float = 1.2
    #: error growing towards the image corners (walls curve at the borders, iai_kinect2 issue
    #: 198; libfreenect2 issue 319 shows the same bending on a table): ``c r^4`` with r the
    #: normalised radius (1 at the corners), c per camera uniform in this range, mm (chosen from
    #: the centimetre-scale bending in the issues' screenshots).
    corner_mm: tuple[float, float] = (0.0, 0.0)
    #: multipath at concave junctions (libfreenect2 issue 319: "interior corner reflection
    #: artifact common to ToF sensors"; a hand on the table, the body against the table edge read
    #: 1-5 cm too far): a one-bounce form factor over ring samples, scaled so a wall 2-3 cm
    #: above its right-angle junction with a floor (albedo 0.6, 2 m away) reads ``multipath_mm``
    #: too far (chosen 30 mm, mid-range of the issue's 1-5 cm); it falls off over
    #: ``multipath_range_m`` and is capped at twice the amplitude.
    multipath_mm: float = 0.0
    multipath_range_m: float = 0.12
    #: ToF motion blur: a depth frame is computed from nine raw captures (three frequencies x
    #: three phases, libfreenect2's depth packet) spread over ``blur_window_s``; a moving surface
    #: is averaged over the window and a moving edge gives mixed (smeared) depths, of which
    #: libfreenect2's consistency check rejects ``blur_reject``. Window chosen 20 ms of the
    #: 33 ms frame.
    blur_window_s: float = 0.0
    blur_reject: float = 0.5
    #: four-camera interference (libfreenect2 issue 424: four Kinects on one object, "the depth
    #: measurements seem to 'pull' away from the camera in a periodic nature"; Microsoft's SDK
    #: the same): per camera, episodes of ``interference_on_s`` every ``interference_off_s`` on
    #: average, during which the depth is pulled away by up to ``interference_mm`` (a slow
    #: periodic beat) and ``interference_holes`` of the pixels drop out in clumps.
    interference_mm: float = 0.0
    interference_beat_hz: tuple[float, float] = (0.5, 2.0)
    interference_on_s: tuple[float, float] = (1.0, 4.0)
    interference_off_s: float = 10.0
    interference_holes: float = 0.0

    # -- colour ----------------------------------------------------------------------------
    #: the Kinect v2 sends colour as MJPEG (libfreenect2 decodes it with TurboJPEG); quality of
    #: the re-encode at the 640x360 render scale (0 = off; chosen 80: 8x8 blocks and chroma
    #: bleeding at the gown/glove edges as on real frames).
    jpeg_quality: int = 0
    #: cast shadows from a ceiling lamp (a shadow map of the moving objects) and specular
    #: highlights (latex gloves, steel), off when False.
    shadows: bool = False
    shadow_ambient: float = 0.55  # fraction of the direct light left in a shadow (room light)
    lamp_world: tuple[float, float, float] = (0.45, 0.10, 2.75)
    highlights: bool = False
    #: registration error of the SD colour registration (factory parameters): the colour
    #: lookup is off by a per-camera shift of this many pixels (1-2 px, issue 12).
    registration_px: tuple[float, float] = (0.0, 0.0)

    # -- timing ----------------------------------------------------------------------------
    #: a real kinect2_bridge gives the registered colour the depth's stamp: the true colour lag
    #: (timing.TimingModel.colour_lag) is hidden from the receiver.
    colour_depth_stamp: bool = False
    #: host latency between capture and the bridge's stamp (stamps are host time): per camera a
    #: mean uniform in ``host_latency_s`` plus per-frame jitter; the frame a tick gets is the
    #: newest one finished, so the true skew between cameras grows while stamps stay aligned.
    #: Chosen 10-60 ms + 12 ms jitter: with the 30 Hz phase this puts up to ~90 ms between the
    #: views of one set, within the thesis's 0.3 s tolerance and its "same part of the body in
    #: different positions" (thesis 3.1, Fig. 3.21). 0 = off.
    host_latency_s: tuple[float, float] = (0.0, 0.0)
    host_jitter_s: float = 0.012
    #: bursty drops, a two-state Gilbert-Elliott model per camera (issue 12: ~10% loss in
    #: 0.5-2 s gaps): good spells exponential with this mean, bad spells uniform in
    #: ``burst_s``, all streams of the camera lost with ``burst_loss`` in a bad spell.
    burst_good_mean_s: float = 0.0
    burst_s: tuple[float, float] = (0.5, 2.0)
    burst_loss: float = 0.9
    #: rate halving: bridges falling from 30 to 15 Hz for seconds under load (issue 12).
    halving_good_mean_s: float = 0.0
    halving_s: tuple[float, float] = (2.0, 6.0)

    # -- clutter ---------------------------------------------------------------------------
    #: a second person (a nurse) walks through behind the table in this fraction of sequences
    nurse_fraction: float = 0.0
    trolley: bool = False
    drapes: bool = False

    @property
    def any_depth_effect(self) -> bool:
        """Whether any depth-image effect is on (else the clean depth path runs)."""
        return any((self.lateral_sd_px, self.bilateral_gain, self.wiggle_mm, self.corner_mm[1],
                    self.multipath_mm, self.blur_window_s, self.interference_mm, self.interference_holes))

    @property
    def any_colour_effect(self) -> bool:
        """Whether any colour-image effect is on."""
        return bool(self.jpeg_quality or self.shadows or self.highlights or self.registration_px[1])

    @property
    def any_timing_effect(self) -> bool:
        """Whether any timing effect (stamps, drops, rate halving) is on."""
        return bool(self.colour_depth_stamp or self.host_latency_s[1] or self.burst_good_mean_s
                    or self.halving_good_mean_s)

    def without(self, *names: str) -> "Realism":
        """A copy with the named fields back at their clean values (for ablations and tests)."""
        clean = {f.name: f.default for f in fields(Realism)}
        for n in names:
            if n not in clean:
                raise RealismError(f"no realism field {n!r}")
        return replace(self, **{n: clean[n] for n in names})


CLEAN = Realism()
THESIS = Realism(
    name="thesis",
    lateral_sd_px=1.6,
    bilateral_gain=2.5,
    wiggle_mm=3.0,
    corner_mm=(8.0, 20.0),
    multipath_mm=30.0,
    blur_window_s=0.020,
    interference_mm=15.0,
    interference_holes=0.06,
    jpeg_quality=80,
    shadows=True,
    highlights=True,
    registration_px=(1.0, 2.0),
    colour_depth_stamp=True,
    host_latency_s=(0.010, 0.060),
    burst_good_mean_s=12.5,
    halving_good_mean_s=25.0,
    nurse_fraction=0.4,
    trolley=True,
    drapes=True,
)
LEVELS = {"clean": CLEAN, "thesis": THESIS}
#: the level ``fivesix synth`` / ``fivesix eval`` and every Workcell use when none is given
DEFAULT_REALISM = "thesis"


def realism_level(level: "Realism | str | None" = None) -> Realism:
    """The :class:`Realism` for a level name (``None``: :data:`DEFAULT_REALISM`), or ``level``
    itself. Raises :class:`RealismError` for an unknown name."""
    if isinstance(level, Realism):
        return level
    name = DEFAULT_REALISM if level is None else level
    if name not in LEVELS:
        raise RealismError(f"unknown realism level {name!r}; choose one of {sorted(LEVELS)}")
    return LEVELS[name]
