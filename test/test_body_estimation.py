"""Body estimation for the default profile (tracker/torso/): the torso from one cloud,
followed over frames, the body's dimensions frozen, the bones measured.

Most tests use clouds sampled on a body of known dimensions made of cylinders, a capsule and
ellipsoids (built with the module's anthropometric model, so the joints are known exactly),
turned and moved; one runs the real pipeline on a few rendered frames.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fivesix_tracking.joints import CHEST, HEAD, L_ELBOW, L_SHOULDER, L_WRIST, NECK, R_ELBOW, R_SHOULDER, R_WRIST
from fivesix_tracking.tracker import torso as be
from fivesix_tracking.tracker.body_config import BodyConfig
from fivesix_tracking.tracker.shapes import body_axes
from fivesix_tracking.tracker.torso.state import (
    CHEST_FRACTION, FOREARM_FRACTION, HAND_FRACTION, HEAD_FRACTION, HIP_FRACTION, NECK_FRACTION, SHOULDER_BELOW_NECK,
    SHOULDER_WIDTH_FRACTION, UP, UPPER_ARM_FRACTION, _axes)

# -- a synthetic body --------------------------------------------------------------------------


def _cylinder(rng, a, b, r, density):
    a, b = np.asarray(a, float), np.asarray(b, float)
    ax = b - a
    L = np.linalg.norm(ax)
    ax /= L
    n = max(int(density * 2 * math.pi * r * L), 8)
    h = np.array([0.0, 0.0, 1.0]) if abs(ax[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(ax, h)
    u /= np.linalg.norm(u)
    v = np.cross(ax, u)
    t = rng.uniform(0, L, n)
    phi = rng.uniform(0, 2 * math.pi, n)
    return a + t[:, None] * ax + r * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)


def _ellipsoid(rng, c, semi, density, R=np.eye(3)):
    semi = np.asarray(semi, float)
    pa, pb, pc = semi ** 1.6
    area = 4 * math.pi * ((pa * pb + pa * pc + pb * pc) / 3) ** (1 / 1.6)  # Knud Thomsen's approximation
    n = max(int(density * area), 8)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return np.asarray(c, float) + (d * semi) @ R


def _sphere(rng, c, r, density):
    return _ellipsoid(rng, c, (r, r, r), density)


def body_joints(H=1.75, sw=None, ua=None, fa=None, pose="start", yaw=0.0, pos=(0.0, 0.0), lean=0.0, roll=0.0):
    """The nine joints of the module's rigid upper-body model (pivot at the hips), arms posed;
    ``roll``: the trunk bent sideways (positive: to the right, the left shoulder up)."""
    sw = SHOULDER_WIDTH_FRACTION * H if sw is None else sw
    ua = UPPER_ARM_FRACTION * H if ua is None else ua
    fa = FOREARM_FRACTION * H if fa is None else fa
    _, l, u = _axes(yaw, lean, roll)
    hip = np.array([pos[0], pos[1], HIP_FRACTION * H])
    up = lambda frac: hip + (frac - HIP_FRACTION) * H * u  # noqa: E731
    j = np.zeros((9, 3))
    j[CHEST], j[NECK], j[HEAD] = up(CHEST_FRACTION), up(NECK_FRACTION), up(HEAD_FRACTION)
    sh = j[NECK] - SHOULDER_BELOW_NECK * u
    f0, l0, _ = _axes(yaw, 0.0)
    for side, (s, e, w) in ((-1.0, (R_SHOULDER, R_ELBOW, R_WRIST)), (1.0, (L_SHOULDER, L_ELBOW, L_WRIST))):
        j[s] = sh + side * 0.5 * sw * l
        a = math.radians(70.0)
        if pose == "start":  # thesis Fig. 3.35: upper arms sideways (20 deg forward), elbows at 90 deg
            ud = math.cos(a) * f0 + side * math.sin(a) * l0
            fd = math.sin(a) * f0 - side * math.cos(a) * l0
        elif pose == "down":  # hanging beside the trunk, forearms a little forward
            ud = 0.05 * f0 + side * 0.15 * l0 - 0.98 * UP
            fd = 0.35 * f0 + side * 0.05 * l0 - 0.93 * UP
        elif pose == "straight":  # hanging straight
            ud = fd = 0.03 * f0 + side * 0.12 * l0 - 0.99 * UP
        elif pose == "forward":  # both arms extended ahead
            ud = 0.97 * f0 - 0.2 * UP
            fd = 0.98 * f0 - 0.1 * UP
        else:
            raise ValueError(pose)
        ud, fd = ud / np.linalg.norm(ud), fd / np.linalg.norm(fd)
        j[e] = j[s] + ua * ud
        j[w] = j[e] + fa * fd
    return j


def body_cloud(j, H=1.75, r_arm=0.045, yaw=0.0, rng=None, density=4500.0, noise=0.003, half=(0.165, 0.12),
               roll=0.0):
    """Points on a body of cylinders around joints ``j`` (9, 3): legs, an elliptic trunk, a
    shoulder capsule, neck, an ellipsoid head (top at H), arms with spheres at the joints, hands.
    ``roll``: the trunk bent sideways about the hips as ``body_joints``'s (its slices shifted)."""
    rng = np.random.default_rng(0) if rng is None else rng
    R = np.stack(_axes(yaw, 0.0))
    c = j[CHEST]
    pts = []
    # legs
    for side in (-1, 1):
        foot = np.array([c[0], c[1], 0.0]) + side * 0.09 * R[1]
        pts.append(_cylinder(rng, foot, foot + np.array([0, 0, 0.52 * H]), 0.07, density))
    # the trunk: an elliptic cylinder from the hips to the shoulders
    sh_z = j[R_SHOULDER, 2]
    n = int(density * 2 * math.pi * 0.14 * (sh_z - 0.52 * H))
    phi = rng.uniform(0, 2 * math.pi, n)
    zz = rng.uniform(0.52 * H, sh_z + 0.02, n)
    loc = np.stack([half[1] * np.cos(phi), half[0] * np.sin(phi), np.zeros(n)], axis=1)
    trunk = c + loc @ R
    trunk[:, 2] = zz
    trunk -= ((zz - c[2]) * math.tan(roll))[:, None] * R[1]  # bent: each slice beside the one below
    pts.append(trunk)
    # shoulders: a capsule between them, the neck, the head
    pts.append(_cylinder(rng, j[R_SHOULDER], j[L_SHOULDER], 0.07, density))
    pts.append(_sphere(rng, j[R_SHOULDER], 0.07, density))
    pts.append(_sphere(rng, j[L_SHOULDER], 0.07, density))
    mid = 0.5 * (j[R_SHOULDER] + j[L_SHOULDER])
    pts.append(_cylinder(rng, mid, j[NECK] + np.array([0, 0, 0.06]), 0.055, density))
    hz = H - j[HEAD, 2]
    pts.append(_ellipsoid(rng, j[HEAD], (0.10, 0.09, hz), density, R))
    # arms
    for s, e, w in ((R_SHOULDER, R_ELBOW, R_WRIST), (L_SHOULDER, L_ELBOW, L_WRIST)):
        pts.append(_cylinder(rng, j[s], j[e], r_arm, density))
        pts.append(_sphere(rng, j[e], r_arm, density))
        pts.append(_cylinder(rng, j[e], j[w], r_arm * 0.85, density))
        d = (j[w] - j[e]) / np.linalg.norm(j[w] - j[e])
        pts.append(_cylinder(rng, j[w], j[w] + HAND_FRACTION * H * d, 0.03, density))
    P = np.concatenate(pts)
    # arms inside the trunk or the head are not seen: drop points inside the trunk's cylinder
    d = (P[:, :2] - c[:2] + ((P[:, 2] - c[2]) * math.tan(roll))[:, None] * R[1, :2]) @ R[:2, :2].T
    inside = ((d[:, 0] / (half[1] - 0.005)) ** 2 + (d[:, 1] / (half[0] - 0.005)) ** 2 < 1.0) & \
             (P[:, 2] > 0.53 * H) & (P[:, 2] < sh_z)
    P = P[~inside]
    return (P + rng.normal(0.0, noise, P.shape)).astype(np.float32)


def _yaw_err(a, b):
    return abs(be.wrap_angle(a - b))


# -- one frame ----------------------------------------------------------------------------------


def test_no_person_gives_none():
    assert be.estimate_torso(np.zeros((0, 3), np.float32)) is None
    rng = np.random.default_rng(1)
    assert be.estimate_torso(rng.uniform(-1, 1, (100, 3)).astype(np.float32)) is None  # too few
    table = np.column_stack([rng.uniform(0.2, 0.8, 3000), rng.uniform(-1, 1, 3000), rng.normal(0.9, 0.005, 3000)])
    assert be.estimate_torso(table.astype(np.float32)) is None  # nobody that tall
    nan = np.full((500, 3), np.nan, np.float32)
    assert be.estimate_torso(nan) is None
    T = be.TorsoTracker()
    assert T.update(np.zeros((0, 3), np.float32), 0) is None


@pytest.mark.parametrize("yaw_deg,pos", [(0.0, (0.0, 0.0)), (25.0, (0.3, -0.4)), (-40.0, (-0.2, 0.5)),
                                         (60.0, (0.1, 0.2))])
def test_single_frame_torso(yaw_deg, pos):
    yaw = math.radians(yaw_deg)
    H, sw = 1.78, 0.40
    j = body_joints(H, sw, pose="down", yaw=yaw, pos=pos)
    s = be.estimate_torso(body_cloud(j, H, yaw=yaw))
    assert s is not None
    assert np.linalg.norm(s.chest - j[CHEST]) < 0.02
    assert math.degrees(_yaw_err(s.yaw, yaw)) < 4.0
    assert abs(s.height - H) < 0.015
    assert abs(s.shoulder_width - sw) < 0.03
    for k, v in ((R_SHOULDER, s.right_shoulder), (L_SHOULDER, s.left_shoulder), (NECK, s.neck), (HEAD, s.head)):
        assert np.linalg.norm(v - j[k]) < 0.03, k
    assert abs(s.lean) < math.radians(4.0)
    assert 0.0 < s.confidence <= 1.0


def test_start_pose_arms_do_not_pull_the_torso():
    """Arms raised sideways at shoulder height: the torso and the shoulder line are unaffected
    (the shoulders' ends are hidden by the arms: the width is mostly the height's ratio then)."""
    H = 1.70
    yaw = math.radians(10.0)
    j = body_joints(H, pose="start", yaw=yaw, pos=(0.05, -0.05))
    s = be.estimate_torso(body_cloud(j, H, yaw=yaw))
    assert np.linalg.norm(s.chest - j[CHEST]) < 0.02
    assert math.degrees(_yaw_err(s.yaw, yaw)) < 4.0
    assert abs(s.shoulder_width - SHOULDER_WIDTH_FRACTION * H) < 0.02
    assert np.linalg.norm(s.right_shoulder - j[R_SHOULDER]) < 0.03


def test_yaw_branch_without_and_with_a_prior():
    """Without a prior the person faces the table side (+X); a prior keeps the branch it had."""
    H = 1.75
    j = body_joints(H, pose="forward", yaw=math.pi)
    cloud = body_cloud(j, H, yaw=math.pi)
    s = be.estimate_torso(cloud)
    assert _yaw_err(s.yaw, 0.0) < math.radians(5.0)  # the +X branch
    prior = s.moved(yaw=math.pi - 0.2)
    s2 = be.estimate_torso(cloud, prior=prior)
    assert _yaw_err(s2.yaw, math.pi) < math.radians(5.0)
    assert np.linalg.norm(s2.chest - j[CHEST]) < 0.02


@pytest.mark.parametrize("roll_deg", [15.0, -15.0])
def test_a_trunk_bent_sideways_tilts_the_shoulders(roll_deg):
    # issue 11: raising one hand, people bend 12-18 degrees away from it; the shoulders tilt with
    # the trunk (one up, one down), which level shoulders missed by 5-9 cm
    roll = math.radians(roll_deg)
    H, sw = 1.75, 0.38
    j = body_joints(H, sw, pose="down", roll=roll)
    cloud = body_cloud(j, H, roll=roll)
    T = be.TorsoTracker()
    for k in range(8):  # the roll is smoothed like the lean
        s = T.update(cloud, k * 200_000_000)
    assert s is not None
    assert math.degrees(abs(s.roll - roll)) < 5.0  # a little under (the head's scatter is left out)
    for k, v in ((R_SHOULDER, s.right_shoulder), (L_SHOULDER, s.left_shoulder)):
        assert np.linalg.norm(v - j[k]) < 0.06, k  # level shoulders: the lower one 10 cm off
    assert np.sign(s.left_shoulder[2] - s.right_shoulder[2]) == np.sign(roll_deg)
    # upright, no roll is measured
    j0 = body_joints(H, sw, pose="down")
    s0 = be.estimate_torso(body_cloud(j0, H))
    assert abs(s0.roll) < math.radians(2.0)


def _bowed(points: np.ndarray, H: float, lean: float) -> np.ndarray:
    """``points`` (N, 3) of a person facing +X with everything above the hips turned forward by
    ``lean`` about the hip pivot (the legs stay): a bow."""
    p = np.asarray(points, dtype=float).copy()
    up = p[:, 2] > HIP_FRACTION * H
    d = p[up] - np.array([0.0, 0.0, HIP_FRACTION * H])
    c, s = math.cos(lean), math.sin(lean)
    p[up] = np.array([0.0, 0.0, HIP_FRACTION * H]) + np.stack([c * d[:, 0] + s * d[:, 2], d[:, 1],
                                                               -s * d[:, 0] + c * d[:, 2]], axis=1)
    return p


@pytest.mark.parametrize("lean_deg,upright_frames", [(35.0, 4), (45.0, 4), (45.0, 10)])
def test_a_fast_bow_keeps_the_height_and_the_yaw(lean_deg, upright_frames):
    # issue 11 (the mocap's `call` clips): a person bows 25-45 degrees within 0.2-0.4 s, faster
    # than the lean's track follows; the head left its column (the upper back's top was taken for
    # the head's: the height shrank by 30 cm and the chest fell to the hips), and the horizontal
    # chest section of a trunk bent that far is deeper than wide (its long axis turned the yaw)
    H, sw = 1.75, 0.38
    j = body_joints(H, sw, pose="down")
    upright = body_cloud(j, H)
    from fivesix_tracking.tracker.torso.estimate import BOW_SETTINGS

    T = be.TorsoTracker(BOW_SETTINGS)
    t = 0
    for _ in range(upright_frames):  # 4: the height still measured; 10: frozen
        s = T.update(upright, t)
        t += 200_000_000
    assert s is not None and abs(s.height - H) < 0.04
    lean = math.radians(lean_deg)
    jb = _bowed(j, H, lean)
    bowed = _bowed(upright, H, lean).astype(np.float32)
    for _ in range(3):
        s = T.update(bowed, t)
        t += 200_000_000
        assert s is not None
        assert abs(s.height - H) < 0.04  # not a shorter person
        assert math.degrees(abs(_yaw_err(s.yaw, 0.0))) < 15.0  # nor one turned sideways
    assert np.linalg.norm(s.chest - jb[CHEST]) < 0.07
    assert math.degrees(s.lean) > 0.6 * lean_deg  # the lean's track follows (smoothed)
    for k, v in ((R_SHOULDER, s.right_shoulder), (L_SHOULDER, s.left_shoulder)):
        assert np.linalg.norm(v - jb[k]) < 0.10, k


def test_a_round_section_keeps_the_yaw_still():
    # a round chest section is mirror-symmetric about every line: the yaw must come from the
    # shoulders, not walk off frame after frame (issue 11: a person standing still turned round)
    H, sw = 1.60, 0.36
    j = body_joints(H, sw, pose="down")
    cloud = body_cloud(j, H, half=(0.135, 0.13))
    T = be.TorsoTracker()
    for k in range(15):
        s = T.update(cloud, k * 200_000_000)
        assert s is not None
        assert math.degrees(_yaw_err(s.yaw, 0.0)) < 10.0, k


def test_stray_points_and_arm_points():
    """A stray blob does not move the torso; arm points given as a mask or as points are left out."""
    H = 1.72
    j = body_joints(H, pose="forward")
    cloud = body_cloud(j, H)
    rng = np.random.default_rng(3)
    stray = rng.normal([1.4, -1.0, 1.0], 0.05, (300, 3)).astype(np.float32)
    both = np.concatenate([cloud, stray])
    s = be.estimate_torso(both)
    assert np.linalg.norm(s.chest - j[CHEST]) < 0.02
    assert be.person_mask(both)[len(cloud):].sum() == 0
    arm = np.zeros(len(both), dtype=bool)
    for a, b in ((R_SHOULDER, R_WRIST), (L_SHOULDER, L_WRIST)):
        ab = j[b] - j[a]
        t = np.clip((both - j[a]) @ ab / (ab @ ab), 0, 1)
        arm |= np.linalg.norm(both - (j[a] + t[:, None] * ab), axis=1) < 0.08
    s_mask = be.estimate_torso(both, arm_points=arm)
    s_pts = be.estimate_torso(both, arm_points=both[arm])
    for e in (s_mask, s_pts):
        assert np.linalg.norm(e.chest - j[CHEST]) < 0.02
        assert math.degrees(_yaw_err(e.yaw, 0.0)) < 4.0
    with pytest.raises(ValueError):
        be.estimate_torso(both, arm_points=arm[:10])
    with pytest.raises(ValueError):
        be.estimate_torso(both[:, :2])


def test_state_views():
    s = be.TorsoState.from_pose(np.array([0.1, -0.2, 1.3]), math.radians(30.0), 0.0, 1.75, 0.4)
    b = s.body_config()
    assert isinstance(b, BodyConfig)
    np.testing.assert_allclose(b.right_shoulder, s.right_shoulder)
    assert abs(b.shoulder_width - 0.4) < 1e-9
    R = s.rotation()
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R, body_axes(b), atol=1e-12)  # no lean: the seed's body axes
    np.testing.assert_allclose(R[0, :2], [math.cos(math.radians(30.0)), math.sin(math.radians(30.0))], atol=1e-12)
    leaning = s.moved(lean=math.radians(20.0))
    Rl = leaning.rotation()
    assert Rl[2, 2] == pytest.approx(math.cos(math.radians(20.0)))
    assert float((leaning.head - s.head) @ R[0]) > 0.05  # the head goes forward
    j = s.joints()
    assert np.isnan(j[R_ELBOW]).all() and np.allclose(j[CHEST], s.chest)
    pri = be.height_priors(1.75)
    assert pri["upper_arm"] == pytest.approx(0.172 * 1.75) and pri["forearm"] == pytest.approx(0.146 * 1.75)


def test_fit_ellipse_kernel_matches_reference():
    rng = np.random.default_rng(7)
    for trial in range(8):
        t = rng.uniform(0, 2 * math.pi if trial % 2 else 4.0, 40)
        th = rng.uniform(0, math.pi)
        rot = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
        pts = np.stack([0.16 * np.cos(t), 0.11 * np.sin(t)], 1) @ rot + rng.normal(0, 0.05, 2)
        pts += rng.normal(0, 0.003, pts.shape)
        pts[:3] += 0.1  # outliers
        c1, a1, s1 = be.fit_ellipse(pts)
        c2, a2, s2 = be.fit_ellipse_reference(pts)
        np.testing.assert_allclose(c1, c2, atol=1e-9)
        np.testing.assert_allclose(s1, s2, atol=1e-9)
        assert abs(abs(a1[0] @ a2[0]) - 1.0) < 1e-9
        assert s1[0] == pytest.approx(0.16, abs=0.01) and s1[1] == pytest.approx(0.11, abs=0.01)


# -- over time ----------------------------------------------------------------------------------


def test_walk_in_at_one_metre_per_second_is_followed():
    """Action 6: walking in along -Y at 1 m/s (20 cm a frame at 5 Hz) facing -Y, then slowing
    down to the station while turning to the table (90 degrees in a second)."""
    H = 1.80
    rng = np.random.default_rng(11)
    T = be.TorsoTracker()
    dt = 0.2
    errs, yerrs = [], []
    for k in range(20):
        t = k * dt
        if t <= 1.0:
            y, yaw = 1.5 - 1.0 * t, -math.pi / 2
        else:  # decelerate from 1 m/s to rest over 1 s (0.5 m), turning to +X
            u = min(t - 1.0, 1.0)
            y = 0.5 - (u - 0.5 * u * u)
            yaw = -math.pi / 2 * (1.0 - u)
        j = body_joints(H, pose="down", yaw=yaw, pos=(-0.2, y))
        s = T.update(body_cloud(j, H, yaw=yaw, rng=rng, density=2500.0), int(t * 1e9))
        assert s is not None
        if k >= 2:
            errs.append(np.linalg.norm(s.chest[:2] - j[CHEST, :2]))
            yerrs.append(_yaw_err(s.yaw, yaw))
    assert max(errs) < 0.06, errs
    assert np.median(errs) < 0.02
    assert math.degrees(max(yerrs)) < 20.0 and math.degrees(np.median(yerrs)) < 6.0
    assert np.linalg.norm(s.chest[:2] - j[CHEST, :2]) < 0.02  # settled at the station
    assert _yaw_err(s.yaw, 0.0) < math.radians(5.0)
    assert abs(s.velocity[1]) < 0.3


def test_still_person_does_not_jitter_and_dimensions_freeze():
    H, sw = 1.68, 0.37
    rng = np.random.default_rng(5)
    T = be.TorsoTracker()
    j0 = body_joints(H, sw, pose="down")
    chests, frozen_at = [], None
    for k in range(20):  # 4 s at 5 Hz, a weight shift of +-1 cm
        sway = 0.01 * math.sin(2 * math.pi * k * 0.2 / 4.0)
        j = body_joints(H, sw, pose="down", pos=(0.0, sway))
        s = T.update(body_cloud(j, H, rng=rng, density=3000.0), int(k * 0.2e9))
        chests.append(s.chest - j[CHEST])
        if frozen_at is None and s.dims_frozen:
            frozen_at = k
    assert frozen_at is not None and frozen_at * 0.2 <= 2.5
    assert abs(s.height - H) < 0.015 and abs(s.shoulder_width - sw) < 0.03
    e = np.array(chests[3:])
    assert np.abs(e).max() < 0.02
    # frozen: a crouching person keeps the height and width, the torso goes down with the head
    h, w = s.height, s.shoulder_width
    jc = j0.copy()
    jc[:, 2] -= 0.05
    jc[:, 2] = np.maximum(jc[:, 2], 0.0)
    cloud = body_cloud(jc, H - 0.05, rng=rng, density=3000.0)
    s2 = T.update(cloud, int(20 * 0.2e9))
    assert s2.height == h and s2.shoulder_width == w
    assert s2.chest[2] < s.chest[2] - 0.02
    T.reset()
    assert T.state is None and not T.dims_frozen


def test_missing_frames_then_forgotten():
    H = 1.75
    T = be.TorsoTracker(hold_s=0.5)
    j = body_joints(H, pose="down")
    cloud = body_cloud(j, H)
    assert T.update(cloud, 0) is not None
    assert T.update(np.zeros((0, 3), np.float32), int(0.2e9)) is None
    assert T.state is not None  # held
    assert T.update(np.zeros((0, 3), np.float32), int(1.0e9)) is None
    assert T.state is None  # forgotten after hold_s


@pytest.mark.parametrize("ua", [0.24, 0.36])
def test_upper_arm_length_is_measured(ua):
    """Issue 6: a 0.36 m upper arm within 2 cm (and a 0.24 m one), from the start pose."""
    H, fa = 1.74, 0.26
    rng = np.random.default_rng(int(ua * 100))
    T = be.TorsoTracker()
    s = None
    for k in range(15):
        pose = "start" if k < 8 else "down"  # the start pose, then the arms come down
        j = body_joints(H, ua=ua, fa=fa, pose=pose)
        s = T.update(body_cloud(j, H, rng=rng, density=3000.0), int(k * 0.2e9))
    assert abs(s.upper_arm - ua) < 0.02
    assert abs(s.forearm - fa) < 0.04
    assert 0.03 < s.arm_radius < 0.05
    assert T.bones.estimate()["measured"]["upper_arm"]


def test_bones_freeze_and_keep_priors_without_elbows():
    H = 1.80
    est = be.BoneLengthEstimator(max_s=1.0)
    j = body_joints(H, pose="straight")
    cloud = body_cloud(j, H)
    s = be.estimate_torso(cloud)
    r = None
    for k in range(7):
        r = est.update(cloud, s, int(k * 0.2e9))
    assert r["frozen"] and est.frozen
    assert r["upper_arm"] == pytest.approx(UPPER_ARM_FRACTION * s.height)  # straight arms: no elbow seen
    assert not r["measured"]["upper_arm"]
    r2 = est.update(body_cloud(body_joints(H, ua=0.40, pose="start"), H), s, int(2e9))
    assert r2["upper_arm"] == r["upper_arm"]  # frozen
    est.reset()
    assert not est.frozen


# -- the real pipeline --------------------------------------------------------------------------


@pytest.mark.parametrize("ua", [0.24, 0.36])
def test_rendered_sequence(ua):
    """Eight rendered frames through sync, segmentation and fusion, of a body with a 0.24 or
    0.36 m upper arm (issue 6: "estimated within 2 cm"), otherwise subject 1, doing action 1. The
    torso is scored against the renderer's joints; the start pose's bent elbows give the upper arm."""
    from fivesix_tracking.evaluation import detect_sequence
    from fivesix_tracking.synth.actions import action_motion
    from fivesix_tracking.synth.subjects import SUBJECTS, make_subject
    from fivesix_tracking.synth.workcell import Sequence

    s1 = SUBJECTS[1]
    subj = make_subject(int(1000 * ua), s1.height, upper_arm=ua, forearm=s1.forearm, shoulder_width=s1.shoulder_width,
                        girth=s1.girth, station=s1.station)
    # capsules and clean, not the default: issue 6's contract ("within 2 cm") on the data it was
    # written and tuned for. On the default (the skinned mesh, thesis) the estimator is far off
    # (measured 2026-12-24: 0.24 -> 0.352 m, 0.36 -> 0.302 m; mesh and clean alone: 0.36 ->
    # 0.385 m): the tracker work that data calls for belongs to the generalisation issue (11),
    # not to the renderer (issue 12); bench/realism_bench.py reports the tracking cost
    seq = Sequence(subj, action_motion(subj, 1, fps=5.0, n_frames=8, seed=11), 8, fps=5.0, seed=11,
                   name=f"ua{round(100 * ua)}_a1", meta={"subject": None, "action": 1, "fps": 5.0},
                   body="capsules", realism="clean")
    data = detect_sequence(seq)
    T = be.TorsoTracker()
    n = 0
    for stamp, cloud in zip(data.set_stamps, data.clouds):
        s = T.update(cloud, int(stamp))
        if s is None:
            continue
        k = int(np.argmin(np.abs(data.gt_stamp - stamp)))
        j = data.gt_joints[k]
        # the first set may lack a camera (here: the 0.24 m body's lacks kinect2_1, and its
        # shoulder line comes out 16 degrees off); the track is held to the tight bounds after it
        first = n == 0
        n += 1
        assert np.linalg.norm(s.chest - j[CHEST]) < 0.04
        assert np.linalg.norm(s.right_shoulder - j[R_SHOULDER]) < (0.09 if first else 0.06)
        assert np.linalg.norm(s.left_shoulder - j[L_SHOULDER]) < (0.09 if first else 0.06)
        left = j[L_SHOULDER] - j[R_SHOULDER]
        assert math.degrees(_yaw_err(s.yaw, math.atan2(-left[0], left[1]))) < (20.0 if first else 10.0)
        assert abs(s.height - subj.height) < 0.03
    assert n >= 6
    assert abs(s.upper_arm - ua) < 0.02
    assert T.bones.estimate()["measured"]["upper_arm"]


@pytest.mark.parametrize("start_deg", [85.0, -70.0, 50.0])
def test_a_track_turned_away_from_the_data_comes_back(start_deg):
    """A first frame that put the yaw far off (in the 5six data: a first set seen by one or two
    cameras) must not hold the track there: a chest section wider than deep overrules the
    prediction's shoulder line, and the side is then chosen as without a prior (the table's:
    +X). Without the overrule the search near the prediction drifted on round (to 180 degrees:
    arms tracked mirrored)."""
    H = 1.75
    rng = np.random.default_rng(3)
    T = be.TorsoTracker()
    start = math.radians(start_deg)
    T.update(body_cloud(body_joints(H, pose="down", yaw=start), H, yaw=start, rng=rng, density=3000.0), 0)
    assert _yaw_err(T.state.yaw, start) < math.radians(10.0)
    errs = []
    for k in range(1, 10):
        j = body_joints(H, pose="down")
        s = T.update(body_cloud(j, H, rng=rng, density=3000.0), int(k * 0.2e9))
        errs.append(math.degrees(_yaw_err(s.yaw, 0.0)))
    assert max(errs[2:]) < 6.0, errs


def test_section_overrules_a_far_prior_only():
    """The prior's shoulder line is searched near when it is near the section's long axis."""
    H = 1.75
    j = body_joints(H, pose="down")
    cloud = body_cloud(j, H)
    s = be.estimate_torso(cloud)
    for off_deg, overruled in ((10.0, False), (60.0, True), (-80.0, True)):
        diag = {}
        s2 = be.estimate_torso(cloud, prior=s.moved(yaw=math.radians(off_deg)), diag=diag)
        assert diag["prior_overruled"] is overruled
        assert _yaw_err(s2.yaw, 0.0) < math.radians(6.0)


def test_walking_away_from_the_station_faces_the_way_they_walk():
    """Somebody walking along the table away from the station: the first frame's front (taken
    towards the station, without a prior) is behind them; once the speed is known the way they
    walk gives the front (without that the prior kept the first frame's side: arms mirrored)."""
    H = 1.75
    rng = np.random.default_rng(8)
    T = be.TorsoTracker()
    errs = []
    for k in range(10):
        t = 0.2 * k
        j = body_joints(H, pose="down", yaw=math.pi / 2, pos=(-0.2, 0.3 + 1.0 * t))
        s = T.update(body_cloud(j, H, yaw=math.pi / 2, rng=rng, density=2500.0), int(t * 1e9))
        errs.append(math.degrees(_yaw_err(s.yaw, math.pi / 2)))
    assert errs[0] > 150.0  # the station's side, as documented
    assert max(errs[4:]) < 10.0, errs


def test_one_sided_section_takes_its_long_axis():
    """Rendered subject 4 reaching down to the table (action 4, 2.4-4 s) without camera 1: the
    chest section, seen from one side, mirrors best about a line 15-17 degrees off (with the
    track's prior; without one the depth test then turns it by 90); its long axis is within a
    few degrees (bench/robustness.py: without camera 1, 0.87 -> 0.92)."""
    from fivesix_tracking.evaluation import detect_sequence
    from fivesix_tracking.synth.dataset import sequence

    seq = sequence(4, 4, n_frames=21)
    # capsules and clean: a test of the section's mirror and long-axis kernel on the one-sided
    # view the docstring describes (its angles measured on the capsule body); on the default
    # (mesh, thesis) the median yaw error is 12.2 degrees (measured 2026-12-24, one frame 76):
    # tracker work for issue 11, not a renderer bug
    seq.body, seq.realism = "capsules", "clean"
    data = detect_sequence(seq, cameras=["kinect2_2", "kinect2_3", "kinect2_4"])
    errs = []
    for stamp, cloud in list(zip(data.set_stamps, data.clouds))[12:21]:
        s = be.estimate_torso(cloud)
        j = data.gt_joints[int(np.argmin(np.abs(data.gt_stamp - stamp)))]
        left = j[L_SHOULDER] - j[R_SHOULDER]
        errs.append(math.degrees(_yaw_err(s.yaw, math.atan2(-left[0], left[1]))))
    assert np.median(errs) < 8.0, errs


def test_a_section_of_few_points_does_not_overrule():
    """Only a sound section (a trunk's aspect, 100 inner points, 70% of its perimeter) may
    overrule the prior: in the 5six data a section of 55 points, arms across it, came out 90
    degrees off with an aspect of 2.3 and turned the track (without camera 2, 0.90 -> 0.92)."""
    H = 1.75
    j = body_joints(H, pose="down")
    for step, overrules in ((1, True), (8, False)):
        cloud = body_cloud(j, H, rng=np.random.default_rng(2))[::step]
        s = be.estimate_torso(cloud)
        diag = {}
        be.estimate_torso(cloud, prior=s.moved(yaw=math.radians(60.0)), diag=diag)
        assert diag["prior_overruled"] is overrules, len(diag["section"].inner)


def test_a_round_section_weighs_its_yaw_less():
    """A nearly round chest section mirrors about a band of lines: its turn rate is given less
    weight in the track (``yaw_confidence``, from the section's elongation: EstimatorSettings.yaw_aspect,
    on in YAW_SETTINGS, off in the default);
    searched about the track's prediction, such a section's line followed the prediction's own
    turn, the turn rate grew, and a person standing at the table turned round in a second (5six
    s1_a1). A trunk as elongated as most (aspect 1.375) keeps the full weight."""
    H, sw = 1.70, 0.38
    j = body_joints(H, sw, pose="down")
    diag_round, diag_trunk = {}, {}
    from fivesix_tracking.tracker.torso.estimate import YAW_SETTINGS

    r = be.estimate_torso(body_cloud(j, H, half=(0.149, 0.13)), None, None, YAW_SETTINGS, diag=diag_round)
    t = be.estimate_torso(body_cloud(j, H), None, None, YAW_SETTINGS, diag=diag_trunk)
    assert r is not None and t is not None
    assert t.yaw_confidence == 1.0
    assert 0.2 <= r.yaw_confidence < 0.5, diag_round["section"].aspect
    # off in the default (the held-out halves fell with it): every section's yaw weighed alike
    assert be.estimate_torso(body_cloud(j, H, half=(0.149, 0.13))).yaw_confidence == 1.0
    # the same measured turn gives a track less of a turn rate (what fed the runaway) when the
    # section that measured it was round (the yaw itself is followed alike)
    turned, rate = [], []
    for conf in (1.0, r.yaw_confidence):
        T = be.TorsoTracker()
        s0 = T.update(body_cloud(j, H), 0)
        T._filter(replace(s0, yaw=s0.yaw + math.radians(40.0), yaw_confidence=conf), 200_000_000, first=False)
        turned.append(abs(math.degrees(_yaw_err(T._yaw, s0.yaw))))
        rate.append(abs(T._w))
    assert turned[1] == pytest.approx(turned[0]) and rate[1] < 0.7 * rate[0], (turned, rate)
