"""Joint trajectories from and to CSV files (``--motion FILE.csv``, DESIGN.md).

Header ``t,chest_x,chest_y,chest_z,neck_x,...,left_wrist_z`` (``joints.xyz_columns()``), one row
per sample; metres, t in seconds from 0, strictly increasing. Positions are in the person frame
(origin on the floor under the chest at t = 0, +X facing, +Z up, +Y left), which the synthetic
workcell places at the clinician's station; nothing is re-centred on reading.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..joints import N_JOINTS, xyz_columns
from .actions import Motion, bone_lengths_of

HEADER: tuple[str, ...] = ("t", *xyz_columns())


class MotionFileError(ValueError):
    """A motion CSV that cannot be read or written; the message names the path."""


class CsvMotion(Motion):
    """Samples of a recorded trajectory, interpolated linearly in time (clamped outside)."""

    def __init__(self, times: np.ndarray, joints: np.ndarray, path: str | Path | None = None) -> None:
        self.times = np.asarray(times, dtype=float)
        self.samples = np.asarray(joints, dtype=float).reshape(-1, N_JOINTS, 3)
        self.path = None if path is None else Path(path)
        self.duration = float(self.times[-1])

    def joints(self, t: float | np.ndarray) -> np.ndarray:
        """The nine joints (9, 3) at time ``t`` (s, clamped to the recording), or (T, 9, 3) for an array:
        linear between the samples."""
        scalar = np.ndim(t) == 0
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.times[0], self.times[-1])
        k = np.clip(np.searchsorted(self.times, tt, side="right") - 1, 0, len(self.times) - 2)
        t0, t1 = self.times[k], self.times[k + 1]
        w = ((tt - t0) / (t1 - t0))[:, None, None]
        j = (1.0 - w) * self.samples[k] + w * self.samples[k + 1]
        return j[0] if scalar else j

    def bone_lengths(self) -> np.ndarray:
        """Median length of each bone of ``joints.BONES`` over the rows (m)."""
        return np.median(bone_lengths_of(self.samples), axis=0)


def read_motion_csv(path: str | Path) -> CsvMotion:
    """Read a motion CSV.

    Raises ``MotionFileError`` naming ``path`` and the problem for: a missing or unreadable
    file, a header that is not exactly ``HEADER``, a row with the wrong number of fields, a
    non-numeric or non-finite (NaN, inf) value, fewer than 2 rows, a negative first t, or t not
    strictly increasing.
    """
    p = Path(path)
    try:
        with p.open(newline="", encoding="utf-8-sig") as f:
            rows = [row for row in csv.reader(f) if row and any(c.strip() for c in row)]
    except FileNotFoundError:
        raise MotionFileError(f"{p}: no such motion file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise MotionFileError(f"{p}: cannot read motion file: {e}") from None
    if not rows:
        raise MotionFileError(f"{p}: empty motion file (expected the header {','.join(HEADER[:3])},...)")
    header = [c.strip() for c in rows[0]]
    if header != list(HEADER):
        missing = [c for c in HEADER if c not in header]
        extra = [c for c in header if c not in HEADER]
        if missing:
            problem = f"missing column(s) {', '.join(missing)}"
        elif extra:
            problem = f"unexpected column(s) {', '.join(extra)}"
        else:
            problem = "columns out of order"
        raise MotionFileError(f"{p}: bad header: {problem}; expected {','.join(HEADER)}")
    data = np.empty((len(rows) - 1, len(HEADER)))
    for i, row in enumerate(rows[1:]):
        line = i + 2
        if len(row) != len(HEADER):
            raise MotionFileError(f"{p}: line {line}: {len(row)} fields, expected {len(HEADER)}")
        for c, cell in enumerate(row):
            try:
                data[i, c] = float(cell)
            except ValueError:
                problem = f"not a number: {cell.strip()!r}"
                raise MotionFileError(f"{p}: line {line}, column {HEADER[c]}: {problem}") from None
    bad = ~np.isfinite(data)
    if bad.any():
        i, c = np.argwhere(bad)[0]
        raise MotionFileError(f"{p}: line {i + 2}, column {HEADER[c]}: value is {data[i, c]} (NaN or inf)")
    if len(data) < 2:
        raise MotionFileError(f"{p}: {len(data)} data row(s), need at least 2")
    t = data[:, 0]
    if t[0] < 0:
        raise MotionFileError(f"{p}: line 2: t = {t[0]} is negative (t counts seconds from 0)")
    step = np.diff(t)
    if (step <= 0).any():
        i = int(np.argmax(step <= 0))
        raise MotionFileError(f"{p}: line {i + 3}: t = {t[i + 1]} does not increase (previous row {t[i]})")
    return CsvMotion(t, data[:, 1:].reshape(-1, N_JOINTS, 3), p)


def write_motion_csv(path: str | Path, times: np.ndarray, joints: np.ndarray) -> None:
    """Write ``times`` (N,) and ``joints`` (N, 9, 3) or (N, 27) to ``path`` as a motion CSV
    (micrometre and microsecond precision).

    Raises ``MotionFileError`` naming ``path`` for mismatched shapes, fewer than 2 rows,
    non-finite values, t not strictly increasing, or a file that cannot be written.
    """
    p = Path(path)
    t = np.asarray(times, dtype=float).reshape(-1)
    j = np.asarray(joints, dtype=float)
    if j.shape not in ((t.size, N_JOINTS, 3), (t.size, 3 * N_JOINTS)):
        want = f"({t.size}, 9, 3)"
        raise MotionFileError(f"{p}: joints of shape {j.shape} do not match {t.size} times (want {want})")
    j = j.reshape(t.size, 3 * N_JOINTS)
    if t.size < 2:
        raise MotionFileError(f"{p}: need at least 2 rows, got {t.size}")
    if not (np.isfinite(t).all() and np.isfinite(j).all()):
        raise MotionFileError(f"{p}: times or joints contain NaN or inf")
    if (np.diff(t) <= 0).any():
        raise MotionFileError(f"{p}: times are not strictly increasing")
    try:
        with p.open("w", newline="", encoding="utf-8") as f:
            f.write(",".join(HEADER) + "\n")
            for ti, row in zip(t, j):
                f.write(f"{ti:.6f}," + ",".join(f"{v:.6f}" for v in row) + "\n")
    except OSError as e:
        raise MotionFileError(f"{p}: cannot write motion file: {e}") from None
