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
