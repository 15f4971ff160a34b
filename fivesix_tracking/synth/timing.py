"""When each camera captures, stamps and delivers its streams (DESIGN, "Timing").

True capture times: the host asks every sensor for a frame at each tick ``t0 + i / fps``; each
Kinect free-runs at 30 Hz with its own phase, so it delivers the next frame of its own grid
(0-33 ms later). Colour is grabbed 10-60 ms away from depth (a per-camera lag with per-frame
wobble). Stamps are the capture time on the camera's clock (offset up to +-30 ms) plus host
jitter of a few ms; points are stamped from the same depth frame a little later, as the bridge
writes them separately. Each stream independently loses about 2% of its messages, so depth and
points are occasionally unpaired. The host receives each message 4-30 ms after capture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frames import StreamTime

EPOCH_NS = 1_767_225_600_000_000_000  # 2026-01-01T00:00:00Z: bag stamps look like wall time
SENSOR_PERIOD = 1.0 / 30.0


@dataclass(frozen=True)
class TimingModel:
    clock_offset_max: float = 0.030
    colour_lag: tuple[float, float] = (0.010, 0.060)
    jitter_sd: float = 0.002
    drop_rate: float = 0.02
    points_delay: tuple[float, float] = (0.0005, 0.004)
    transport: tuple[float, float] = (0.004, 0.030)


@dataclass(frozen=True)
class CameraClock:
    offset: float  # camera clock - true time (s)
    phase: float  # phase of the sensor's own 30 Hz grid (s)
    colour_lag: float  # signed: colour time - depth time (s)


@dataclass(frozen=True)
class FrameTimes:
    """One camera, one tick: true capture times and what gets stamped/delivered (None = dropped)."""

    t_depth: float  # true time (s, relative to t0) the depth image shows
    t_colour: float  # true time the colour image shows
    depth: StreamTime | None
    colour: StreamTime | None
    points: StreamTime | None


def make_clocks(n: int, rng: np.random.Generator, model: TimingModel = TimingModel()) -> list[CameraClock]:
    """One clock per camera: a random offset, 30 Hz phase and colour lag."""
    lo, hi = model.colour_lag
    return [
        CameraClock(
            offset=float(rng.uniform(-model.clock_offset_max, model.clock_offset_max)),
            phase=float(rng.uniform(0.0, SENSOR_PERIOD)),
            colour_lag=float(rng.choice([-1.0, 1.0]) * rng.uniform(lo + 0.01, hi - 0.01)),
        )
        for _ in range(n)
    ]


def _ns(t: float) -> int:
    return EPOCH_NS + int(round(t * 1e9))


def frame_times(i: int, fps: float, clock: CameraClock, rng: np.random.Generator,
                model: TimingModel = TimingModel()) -> FrameTimes:
    """The capture, stamp and receive times of frame ``i`` of one camera (each stream's None when dropped)."""
    tick = i / fps
    # next frame of this sensor's 30 Hz grid at or after the tick
    k = np.ceil((tick - clock.phase) / SENSOR_PERIOD - 1e-9)
    t_depth = float(clock.phase + k * SENSOR_PERIOD + rng.normal(0.0, 0.0005))
    lo, hi = model.colour_lag
    lag = np.sign(clock.colour_lag) * np.clip(abs(clock.colour_lag) + rng.normal(0.0, 0.004), lo, hi)
    t_colour = float(t_depth + lag)

    def stamp(t_capture: float, extra: float = 0.0) -> StreamTime | None:
        if rng.random() < model.drop_rate:
            return None
        s = t_capture + clock.offset + extra + rng.normal(0.0, model.jitter_sd)
        recv = t_capture + extra + rng.uniform(*model.transport)
        return StreamTime(_ns(s), _ns(recv))

    depth = stamp(t_depth)
    colour = stamp(t_colour)
    points = stamp(t_depth, float(rng.uniform(*model.points_delay)))
    return FrameTimes(t_depth, t_colour, depth, colour, points)


# ---------------------------------------------------------------------------------------------
# The timing effects of the realism levels (synth.realism); ``clean`` uses frame_times alone.
# ---------------------------------------------------------------------------------------------


def spells(rng: np.random.Generator, duration: float, good_mean_s: float,
           bad_s: tuple[float, float]) -> np.ndarray:
    """(n, 2) start/end times (s) of the bad spells of a two-state (Gilbert-Elliott) process over
    ``[0, duration)``: good spells exponential with mean ``good_mean_s``, bad ones uniform in
    ``bad_s``; starts in the stationary state. ``good_mean_s <= 0``: none."""
    if good_mean_s <= 0:
        return np.zeros((0, 2))
    mb = 0.5 * (bad_s[0] + bad_s[1])
    t = -float(rng.uniform(0.0, good_mean_s + mb))  # a random phase of the alternation
    out = []
    while t < duration:
        t += float(rng.exponential(good_mean_s))
        b = float(rng.uniform(*bad_s))
        if t + b > 0 and t < duration:
            out.append((max(t, 0.0), t + b))
        t += b
    return np.array(out).reshape(-1, 2)


def in_spell(t: float, sp: np.ndarray) -> bool:
    """Whether time ``t`` lies in one of the spells ``sp`` ((n, 2) start/end)."""
    return bool(np.any((sp[:, 0] <= t) & (t < sp[:, 1]))) if len(sp) else False


@dataclass(frozen=True)
class CameraTimeline:
    """One camera's slow timing state over a sequence (drawn once, so any frame is reproducible
    on its own): mean host latency, bursty-drop spells, 15 Hz spells."""

    latency: float
    bursts: np.ndarray
    halvings: np.ndarray


def make_timelines(n: int, seed: int, duration: float, realism) -> list[CameraTimeline]:
    """Per camera :class:`CameraTimeline` of a ``realism`` level (synth.realism.Realism), from
    generators of their own (the clean draws are untouched)."""
    out = []
    for k in range(n):
        r = np.random.default_rng([seed, 4271, k])
        lat = float(r.uniform(*realism.host_latency_s)) if realism.host_latency_s[1] > 0 else 0.0
        out.append(CameraTimeline(lat, spells(r, duration, realism.burst_good_mean_s, realism.burst_s),
                                  spells(r, duration, realism.halving_good_mean_s, realism.halving_s)))
    return out


def _latency(seed: int, i: int, cam: int, tl: CameraTimeline, realism) -> float:
    if realism.host_latency_s[1] <= 0:
        return 0.0
    j = np.random.default_rng([seed, i, cam, 4273]).normal(0.0, realism.host_jitter_s)
    return max(0.004, tl.latency + float(j))


def _grid_frame(i: int, fps: float, clock: CameraClock, tl: CameraTimeline, seed: int, cam: int,
                realism) -> tuple[float, int, float]:
    """(sensor period, index on that grid, latency) of the frame tick ``i`` gets."""
    tick = i / fps
    period = SENSOR_PERIOD * (2.0 if in_spell(tick, tl.halvings) else 1.0)
    lat = _latency(seed, i, cam, tl, realism)
    if lat > 0:  # the newest frame the bridge has finished by the tick
        k = int(np.floor((tick - lat - clock.phase) / period + 1e-9))
    else:  # as frame_times: the next frame at or after the tick
        k = int(np.ceil((tick - clock.phase) / period - 1e-9))
    return period, k, lat


def frame_times_realistic(i: int, fps: float, clock: CameraClock, tl: CameraTimeline, rng: np.random.Generator,
                          seed: int, cam: int, realism, model: TimingModel = TimingModel()) -> FrameTimes:
    """:func:`frame_times` with the timing effects of ``realism``: stamps are host time (capture
    plus the host latency, which is hidden); 15 Hz spells (a tick that gets the frame the
    previous tick got is a lost frame); bursty drops (all streams of the camera lost with
    ``burst_loss`` in a bad spell); colour stamped with the depth's stamp."""
    tick = i / fps
    period, k, lat = _grid_frame(i, fps, clock, tl, seed, cam, realism)
    t_depth = float(clock.phase + k * period + rng.normal(0.0, 0.0005))
    lo, hi = model.colour_lag
    lag = np.sign(clock.colour_lag) * np.clip(abs(clock.colour_lag) + rng.normal(0.0, 0.004), lo, hi)
    t_colour = float(t_depth + lag)
    lost = False
    if i > 0:
        p_prev, k_prev, _ = _grid_frame(i - 1, fps, clock, tl, seed, cam, realism)
        lost = p_prev == period and k_prev == k  # the bridge had nothing new for this tick
    if in_spell(tick, tl.bursts) and rng.random() < realism.burst_loss:
        lost = True
    host = lat > 0

    def stamp(t_capture: float, extra: float = 0.0) -> StreamTime | None:
        if rng.random() < model.drop_rate:
            return None
        if host:
            s = t_capture + lat + extra + rng.normal(0.0, model.jitter_sd)
            recv = s + rng.uniform(*model.transport) * 0.25
        else:
            s = t_capture + clock.offset + extra + rng.normal(0.0, model.jitter_sd)
            recv = t_capture + extra + rng.uniform(*model.transport)
        return StreamTime(_ns(s), _ns(recv))

    depth = stamp(t_depth)
    colour = stamp(t_colour)
    points = stamp(t_depth, float(rng.uniform(*model.points_delay)))
    if realism.colour_depth_stamp and colour is not None:
        # the registered colour is made from the depth frame: it has its stamp, or is not sent
        colour = StreamTime(depth.stamp_ns, max(colour.recv_ns, depth.recv_ns)) if depth is not None else None
    if lost:
        depth = colour = points = None
    return FrameTimes(t_depth, t_colour, depth, colour, points)
