"""Motion CSV files: round trip, interpolation, and every way a file can be wrong."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fivesix_tracking.joints import BONES, xyz_columns
from fivesix_tracking.synth.actions import Motion, action_motion
from fivesix_tracking.synth.motion_csv import HEADER, MotionFileError, read_motion_csv, write_motion_csv
from fivesix_tracking.synth.subjects import SUBJECTS


def write_text(path: Path, header: list[str], rows: list[list[object]]) -> Path:
    path.write_text("\n".join([",".join(header)] + [",".join(str(v) for v in r) for r in rows]) + "\n")
    return path


def good_rows(n: int = 3) -> list[list[object]]:
    j = SUBJECTS[1].rest_joints().reshape(-1)
    return [[0.2 * i, *(j + 0.01 * i)] for i in range(n)]


def test_header_is_t_and_the_joint_columns() -> None:
    assert HEADER[0] == "t" and list(HEADER[1:]) == xyz_columns()
    assert HEADER[1:4] == ("chest_x", "chest_y", "chest_z") and HEADER[-1] == "left_wrist_z"


def test_round_trip(tmp_path: Path) -> None:
    m = action_motion(SUBJECTS[3], 5)
    t = m.frame_times()
    j = m.joints(t)
    path = tmp_path / "motion.csv"
    write_motion_csv(path, t, j)
    assert path.read_text().splitlines()[0] == ",".join(HEADER)
    back = read_motion_csv(path)
    assert isinstance(back, Motion)
    assert back.duration == pytest.approx(t[-1], abs=1e-6)
    assert np.abs(back.joints(t) - j).max() < 2e-6
    assert back.bone_lengths().shape == (len(BONES),)
    assert np.abs(back.bone_lengths() - m.bone_lengths()).max() < 1e-5
    # Flat (N, 27) joints are accepted too.
    write_motion_csv(tmp_path / "flat.csv", t, j.reshape(len(t), -1))
    assert np.abs(read_motion_csv(tmp_path / "flat.csv").joints(t) - j).max() < 2e-6


def test_linear_interpolation_and_clamping(tmp_path: Path) -> None:
    t = np.array([0.0, 1.0, 3.0])
    j = np.zeros((3, 9, 3))
    j[1] += 1.0
    j[2] += 3.0
    path = tmp_path / "m.csv"
    write_motion_csv(path, t, j)
    m = read_motion_csv(path)
    assert m.duration == 3.0
    assert m.joints(0.5) == pytest.approx(np.full((9, 3), 0.5))
    assert m.joints(2.0) == pytest.approx(np.full((9, 3), 2.0))
    assert m.joints(np.array([-1.0, 10.0])) == pytest.approx(np.stack([j[0], j[2]]))
    assert m.joints(np.array([0.25, 1.5])).shape == (2, 9, 3)


def test_nothing_is_recentred(tmp_path: Path) -> None:
    rows = good_rows()
    rows[0][1] += 5.0  # chest_x far from the origin at t = 0
    m = read_motion_csv(write_text(tmp_path / "m.csv", list(HEADER), rows))
    assert m.joints(0.0)[0, 0] == pytest.approx(rows[0][1])


def test_bone_lengths_are_the_median(tmp_path: Path) -> None:
    rows = good_rows(5)
    rows[2][16:19] = [9.0, 9.0, 9.0]  # one wild right-wrist sample
    m = read_motion_csv(write_text(tmp_path / "m.csv", list(HEADER), rows))
    sub = SUBJECTS[1]
    assert m.bone_lengths()[4] == pytest.approx(sub.forearm, abs=1e-9)


def check_error(path: Path, *words: str) -> None:
    with pytest.raises(MotionFileError) as info:
        read_motion_csv(path)
    msg = str(info.value)
    assert str(path) in msg
    for w in words:
        assert w in msg, msg
    assert isinstance(info.value, ValueError)


def test_missing_file(tmp_path: Path) -> None:
    check_error(tmp_path / "nope.csv", "no such")


def test_missing_column(tmp_path: Path) -> None:
    header = [c for c in HEADER if c != "neck_y"]
    rows = [r[:5] + r[6:] for r in good_rows()]
    check_error(write_text(tmp_path / "m.csv", header, rows), "header", "neck_y")


def test_wrong_column(tmp_path: Path) -> None:
    header = list(HEADER)
    header[-1] = "left_hand_z"
    check_error(write_text(tmp_path / "m.csv", header, good_rows()), "header", "left_wrist_z")


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "m.csv"
    path.write_text("")
    check_error(path, "empty")


def test_non_numeric(tmp_path: Path) -> None:
    rows = good_rows()
    rows[1][6] = "abc"
    check_error(write_text(tmp_path / "m.csv", list(HEADER), rows), "line 3", "neck_z", "not a number")


def test_short_row(tmp_path: Path) -> None:
    rows = good_rows()
    rows[2] = rows[2][:-1]
    check_error(write_text(tmp_path / "m.csv", list(HEADER), rows), "line 4", "fields")


def test_too_few_rows(tmp_path: Path) -> None:
    check_error(write_text(tmp_path / "m.csv", list(HEADER), good_rows(1)), "at least 2")
    check_error(write_text(tmp_path / "n.csv", list(HEADER), []), "at least 2")


@pytest.mark.parametrize("bad_t", [0.2, 0.1])
def test_non_increasing_t(tmp_path: Path, bad_t: float) -> None:
    rows = good_rows()
    rows[2][0] = bad_t
    check_error(write_text(tmp_path / "m.csv", list(HEADER), rows), "line 4", "increase")


def test_negative_t(tmp_path: Path) -> None:
    rows = good_rows()
    for r in rows:
        r[0] -= 1.0
    check_error(write_text(tmp_path / "m.csv", list(HEADER), rows), "negative")


@pytest.mark.parametrize("value", ["nan", "NaN", "inf"])
def test_nan(tmp_path: Path, value: str) -> None:
    rows = good_rows()
    rows[1][10] = value
    check_error(write_text(tmp_path / "m.csv", list(HEADER), rows), "line 3", "NaN")


def test_write_errors(tmp_path: Path) -> None:
    path = tmp_path / "w.csv"
    with pytest.raises(MotionFileError, match="shape"):
        write_motion_csv(path, np.arange(3.0), np.zeros((2, 9, 3)))
    with pytest.raises(MotionFileError, match="increasing"):
        write_motion_csv(path, np.array([0.0, 0.0]), np.zeros((2, 9, 3)))
    with pytest.raises(MotionFileError, match="NaN"):
        write_motion_csv(path, np.array([0.0, 1.0]), np.full((2, 9, 3), np.nan))
    with pytest.raises(MotionFileError, match=str(tmp_path / "no_dir")):
        write_motion_csv(tmp_path / "no_dir" / "w.csv", np.array([0.0, 1.0]), np.zeros((2, 9, 3)))
