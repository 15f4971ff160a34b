"""The torso of one frame (:func:`estimate_torso`): person, head top, chest section, shoulder
line, yaw, lean and shoulder width from one cloud, with a prior from the last frames."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .person import arm_mask_from, person_mask
from .section import sagittal_yaw, torso_section
from .state import (
    ARM_RADIUS_PRIOR, CHEST_FRACTION, HEAD_FRACTION, HIP_FRACTION, MAX_HEIGHT, MIN_HEIGHT, MIN_PERSON_POINTS,
    NECK_FRACTION, SHOULDER_BELOW_NECK, SHOULDER_WIDTH_FRACTION, TorsoState, _axes, _quantile, wrap_angle)


@dataclass(frozen=True)
class EstimatorSettings:
    """Tunables of :func:`estimate_torso` (metres unless said)."""

    grid_cell: float = 0.05  # the XY occupancy grid that finds the person
    max_points: int = 6000  # the person's points used (an even subsample of more)
    head_radius: float = 0.15  # horizontal radius of the head column around its centre
    head_column_radius: float = 0.20  # the head top is searched this far around the prior's head
    # ... and no higher than this above the head top the prior's height makes (None: no cap)
    head_cap: float | None = 0.10
    trunk_column: bool = True  # without a prior: the head top in the column over the trunk
    trunk_anchor: bool = True  # with a prior: the head column over the trunk the prior's chest band holds
    trunk_column_radius: float = 0.25  # ... of this radius (else: the highest point)
    head_depth: float = 0.14  # the head's centre: from its points this far below the top
    shoulder_band: tuple[float, float] = (0.05, 0.05)  # the shoulder slice: below / above the shoulders
    strip_half: float = 0.07  # half-width of the shoulder strip (about the shoulder girdle's radius)
    strip_reach: float = 0.32  # its half-length along the shoulder line
    max_slice_radius: float = 0.42  # slice points further from the head column are not torso
    yaw_step: float = math.radians(2.0)  # the shoulder-line search
    prior_yaw_window: float = math.radians(20.0)  # searched either side of the prior's yaw
    shoulder_pad: float = 1.6  # the shoulder's flesh beyond the joint along the shoulder line, in arm radii
    arm_clearance: float = 0.12  # arm points nearer than this to the shoulders count as torso
    head_back_offset: float = 0.0  # the head column's centre lies this far behind the head joint
    section_bias: float = 0.005  # the chest section's centre lies this far ahead of the chest joint (clothes)
    lean_limits: tuple[float, float] = (math.radians(-15.0), math.radians(50.0))
    chest_band: tuple[float, float] = (0.25, 0.08)  # the chest slice: this far below the shoulders
    min_aspect: float = 1.12  # a rounder chest section does not give the shoulder line
    # ... nor its mirror symmetry (a round section is symmetric about every line: the search
    # walked to its window's edge frame after frame, a person standing still turned round in a
    # second, issue 11): the shoulder slice's strip gives the line then
    round_to_strip: bool = True
    # a section at least this elongated overrules a prior whose shoulder line is more than
    # ``overrule_gap`` off its long axis (a track that turned away from the data keeps turning)
    overrule_aspect: float = 1.2
    overrule_gap: float = math.radians(35.0)
    overrule_min_inner: int = 100  # ... and holds this many inner points
    overrule_min_coverage: float = 0.7  # ... around this share of its perimeter
    max_aspect: float = 2.0  # a more elongated section is no trunk (arms across it, few points)
    # The turn rate a section's mirror symmetry gives is weighed by its elongation: (aspect - 1)
    # / (yaw_aspect - 1), at least 0.2 (1 from yaw_aspect on; 1.0: off, every section alike). A
    # nearly round section (aspect 1.1-1.2: arms held in front of the chest) mirrors about a band
    # of lines; searched around the track's prediction, its line followed the prediction's own
    # turn, the turn rate grew, and a person standing still at the table turned round in a second
    # (5six s1_a1 at 13.4 s: the yaw went 0 -> -100 deg in five frames, the shoulders swapped,
    # 0.51 at 10 cm; 0.97 with 1.35, the value of ``ellipse_aspect``). **Off by default**: the
    # held-out halves fell with it on (mocap report 0.691 -> 0.651, procedural report 0.784 ->
    # 0.773, 25-frame clips; README "A torso that turns round while standing still").
    # YAW_SETTINGS has it on.
    yaw_aspect: float = 1.0
    # a shoulder line more than this off the prior's: its side is chosen as without a prior
    side_gap: float = math.radians(60.0)
    # a section at least this elongated gives the shoulder line by its long axis when the mirror
    # symmetry's line is more than ``sagittal_gap`` off it
    ellipse_aspect: float = 1.35
    sagittal_gap: float = math.radians(8.0)
    # faster than this (m/s, the prior's ``velocity``: the tracker gives the mean over the last
    # 0.6-1 s, not the filter's, which an arm's swing can kick) along the facing line (within
    # 45 degrees), the person faces the way they walk
    walking_speed: float = 0.6
    # the shoulders' height measured (issue 11: the ratios of the height do not fit everybody):
    # the top of each shoulder (the 97th percentile height of the points over it, a side whose
    # arm is raised past the head left out), less ``shoulder_top_pad``: the glenohumeral joint's
    # centre lies about one upper-arm radius below the shoulder's top (the humeral head, ~2.4 cm
    # radius, under the acromion and the deltoid)
    measure_shoulders: bool = True
    shoulder_top_pad: float = 0.05
    # the trunk's sideways bend (issue 11: raising one hand, people bend 12-18 degrees away from
    # it, the shoulder line tilting with the trunk): the head's centre beside the chest section's,
    # as the lean is the head ahead of it; held within the thoracolumbar lateral flexion, 35
    # degrees (AAOS / Norkin & White)
    measure_roll: bool = True
    roll_limit: float = math.radians(35.0)
    # ... less what a yaw this far off (the shoulder line's typical error, 1 sd) makes of the
    # head's lead (leaning, the head ahead of the section turns sideways with a wrong yaw) and
    # the head centre's own scatter (m): a bend smaller than that is not measured
    roll_yaw_sd: float = math.radians(8.0)
    roll_head_sd: float = 0.015
    # A fast bow (three switches, ``lean_search``, ``unlean_section``, ``vertical_rise``, off by
    # default; ``BOW_SETTINGS`` has them on). The head of a trunk bent forward (issue 11: the
    # mocap's `call` and `bow` people bow 25-50 degrees within 0.2-0.4 s, faster than the lean's
    # track follows; the head left its column, the
    # upper back's top was taken for it and the height shrank by 30 cm): when the head column's
    # top lies more than ``lean_drop`` below the top the prior's height and lean make, the column
    # is searched again without the tracked arms' points, then the head along the arc the upper
    # body sweeps about the hip (a rigid trunk flexing at the hip and the lumbar spine, up to
    # ``lean_limits``' 50 degrees; hip flexion alone reaches 120, thoracolumbar flexion 80, AAOS /
    # Norkin & White): the lean whose head centre holds the most points within
    # ``lean_head_ball`` (a head is about 0.19 m long, 0.15 m wide: Winter), ``lean_step`` apart
    lean_search: bool = False  # off by default: see README (h6-torso), the mocap report half fell
    lean_drop: float = 0.05
    lean_step: float = math.radians(5.0)
    lean_head_ball: float = 0.12
    # the chest section fitted across the trunk's axis, not the level's, from this lean on (the
    # stretch, 1 / cos(lean), is 6% there: less than a trunk's own aspect varies; the lean's
    # estimate is a few degrees off, and a nearly round section must not pass for an elongated one)
    unlean_section: bool = False
    unlean_min: float = math.radians(20.0)
    # bent further than ``unlean_min``, the lean from the head's centre over the section measured
    # in height (the head's top less a head), not along the upright axis's length (that is the
    # same upright; bowing 45 degrees, it put the section's guess 20 cm behind the trunk)
    vertical_rise: bool = False


DEFAULT_SETTINGS = EstimatorSettings()
#: the turn rate of a nearly round section weighed less (off in the default: see ``yaw_aspect``)
YAW_SETTINGS = EstimatorSettings(yaw_aspect=1.35)
# the settings that follow a fast bow (issue 11, h6-torso): measured better on the tune halves'
# bowing clips and the procedural lean clips, worse on the mocap report half (0.698 -> 0.657)
BOW_SETTINGS = EstimatorSettings(lean_search=True, unlean_section=True, vertical_rise=True)


@nb.njit(cache=True)
def _strip_scores(q: np.ndarray, yaws: np.ndarray, half: float, reach: float) -> np.ndarray:
    """For each candidate yaw: the (parabolically weighted) number of points ``q`` (M, 2, relative
    to the torso's centre) inside the strip of half-width ``half`` and half-length ``reach``
    along that yaw's shoulder line."""
    out = np.zeros(len(yaws))
    for k in range(len(yaws)):
        c = math.cos(yaws[k])
        s = math.sin(yaws[k])
        acc = 0.0
        for i in range(q.shape[0]):
            fw = q[i, 0] * c + q[i, 1] * s
            if abs(fw) >= half:
                continue
            lt = -q[i, 0] * s + q[i, 1] * c
            if abs(lt) >= reach:
                continue
            u = fw / half
            acc += 1.0 - u * u
        out[k] = acc
    return out


def shoulder_line(q: np.ndarray, settings: EstimatorSettings = DEFAULT_SETTINGS, around: float | None = None
                  ) -> tuple[float, float, float] | None:
    """The shoulder line through points ``q`` (M, 2) of the shoulder slice, relative to the
    torso's centre: the strip along which the most points lie (the shoulder girdle; arms reaching
    forward lie outside it, arms held sideways along it), then refined by the strip points'
    principal axis. Returns (yaw mod pi, the strip points' median offset forward (m), contrast:
    best score over the score 90 degrees off). ``around``: search only near this yaw."""
    st = settings
    if len(q) < 20:
        return None
    if around is None:
        yaws = np.arange(0.0, math.pi, st.yaw_step)
    else:
        yaws = around + np.arange(-st.prior_yaw_window, st.prior_yaw_window + 1e-9, st.yaw_step)
    q = np.ascontiguousarray(q, dtype=np.float64)
    sc = _strip_scores(q, yaws, st.strip_half, st.strip_reach)
    k = int(np.argmax(sc))
    if not sc[k] > 0:
        return None
    yaw = float(yaws[k])
    # refine: principal axis of the strip's points
    c, s = math.cos(yaw), math.sin(yaw)
    fw = q[:, 0] * c + q[:, 1] * s
    lt = -q[:, 0] * s + q[:, 1] * c
    m = (np.abs(fw) < st.strip_half) & (np.abs(lt) < st.strip_reach)
    if m.sum() >= 10:
        d = q[m] - np.median(q[m], axis=0)
        cov = d.T @ d
        ev, V = np.linalg.eigh(cov)
        major = V[:, 1]
        yaw_r = math.atan2(-major[0], major[1])  # major = left: forward = left x up
        dy = wrap_angle(2.0 * (yaw_r - yaw)) / 2.0  # the same line, either direction
        if abs(dy) < 2.0 * st.yaw_step:
            yaw += dy
            c, s = math.cos(yaw), math.sin(yaw)
            fw = q[:, 0] * c + q[:, 1] * s
            lt = -q[:, 0] * s + q[:, 1] * c
            m = (np.abs(fw) < st.strip_half) & (np.abs(lt) < st.strip_reach)
    off = float(np.median(fw[m])) if m.any() else 0.0
    ortho = _strip_scores(q, np.array([yaw + math.pi / 2.0]), st.strip_half, st.strip_reach)[0]
    return yaw % math.pi, off, float(sc[k] / max(ortho, 1.0))


@nb.njit(cache=True)
def _finite_rows(p):
    """Bool (N,): rows of ``p`` (N, 3) with three finite coordinates."""
    out = np.empty(p.shape[0], dtype=np.bool_)
    for i in range(p.shape[0]):
        out[i] = math.isfinite(p[i, 0]) and math.isfinite(p[i, 1]) and math.isfinite(p[i, 2])
    return out


@nb.njit(cache=True)
def _head_column(P, cx, cy, use_col, r2_col, r2_head, z_cap, depth):
    """The head in the person's points ``P`` (N, 3): the 6th highest z up to ``z_cap`` in the
    column (within ``sqrt(r2_col)`` of (cx, cy) when ``use_col``; all points otherwise, or when
    the column holds fewer than 20), the mean XY of the points up to 6 cm below it, then the mean
    XY of the head's points (within ``sqrt(r2_head)`` of that, 2 cm to ``depth`` below the top). Returns
    (top, head xy (2,), head point count, min z, max z)."""
    n = P.shape[0]
    best = np.full(6, -1e9)  # the six highest z, descending
    z_lo, z_hi = 1e9, -1e9
    cnt = 0
    for i in range(n):
        z = P[i, 2]
        z_lo = min(z_lo, z)
        z_hi = max(z_hi, z)
    for attempt in range(2):
        col = use_col and attempt == 0
        cnt = 0
        best[:] = -1e9
        for i in range(n):
            if col:
                dx = P[i, 0] - cx
                dy = P[i, 1] - cy
                if dx * dx + dy * dy >= r2_col:
                    continue
            z = P[i, 2]
            if z > z_cap:
                continue
            cnt += 1
            if z > best[5]:
                k = 5
                while k > 0 and best[k - 1] < z:
                    best[k] = best[k - 1]
                    k -= 1
                best[k] = z
        if cnt >= 20 or not col:
            break
        use_col = False
    top = best[min(5, cnt - 1)] if cnt > 0 else z_hi
    sx, sy, m = 0.0, 0.0, 0
    for i in range(n):
        z = P[i, 2]
        if z > top - 0.06 and z <= top + 0.05:
            if use_col:
                dx = P[i, 0] - cx
                dy = P[i, 1] - cy
                if dx * dx + dy * dy >= r2_col:
                    continue
            sx += P[i, 0]
            sy += P[i, 1]
            m += 1
    hxy = np.zeros(2)
    if m > 0:
        hxy[0], hxy[1] = sx / m, sy / m
    sx, sy, nh = 0.0, 0.0, 0
    for i in range(n):
        z = P[i, 2]
        if z > top - depth and z < top - 0.02:
            dx = P[i, 0] - hxy[0]
            dy = P[i, 1] - hxy[1]
            if dx * dx + dy * dy < r2_head:
                sx += P[i, 0]
                sy += P[i, 1]
                nh += 1
    if nh >= 10:
        hxy[0], hxy[1] = sx / nh, sy / nh
    return top, hxy, nh, z_lo, z_hi


@nb.njit(cache=True)
def _slice(P, arm, z_lo, z_hi, cx, cy, r2, with_arm):
    """Indices of the points of ``P`` (N, 3) with z in (z_lo, z_hi) within sqrt(r2) of (cx, cy)
    in XY, leaving out ``arm`` points unless ``with_arm``."""
    out = np.empty(P.shape[0], dtype=np.int64)
    m = 0
    for i in range(P.shape[0]):
        z = P[i, 2]
        if z <= z_lo or z >= z_hi or (arm[i] and not with_arm):
            continue
        dx = P[i, 0] - cx
        dy = P[i, 1] - cy
        if dx * dx + dy * dy < r2:
            out[m] = i
            m += 1
    return out[:m]


def estimate_torso(cloud: np.ndarray, prior: TorsoState | None = None, arm_points: np.ndarray | None = None,
                   settings: EstimatorSettings = DEFAULT_SETTINGS, diag: dict | None = None) -> TorsoState | None:
    """The torso of one fused cloud (N, 3) (workcell frame; non-finite rows ignored), or None
    when no person is in it.

    How: the person is the largest blob of an XY occupancy grid (:func:`person_mask`); the head
    top (the 6th highest point of the head's column) gives the height, the head column's points
    the head's centre; a slice of the chest below the arm pits gives the torso's cross-section
    (:func:`torso_section`: an ellipse through the innermost surface around the centre, which
    arms and hands outside the torso do not move), hence the torso's centre; the shoulder line
    is the line across which that section is most mirror-symmetric (:func:`sagittal_yaw`, near
    the prior's yaw or the ellipse's long axis); without a section, the shoulder slice's strip of
    most points (:func:`shoulder_line`); the head's offset ahead of the section gives the lean;
    the shoulder slice's ends along the shoulder line, less the shoulders' flesh, the shoulder
    width. Chest, neck, head and shoulders follow by the rigid upper-body model of
    :meth:`TorsoState.from_pose`.

    ``prior``: the torso expected in this frame (e.g. the tracker's prediction): it picks the
    blob and the head column, narrows the shoulder-line search and picks the yaw's branch
    (without one the person is taken to face the table side, +X, or, walking along the table,
    the station), and supplies the dimensions when they are frozen (``dims_frozen``: then only
    the pose is measured). ``arm_points``: the points the tracked arms explain, a bool mask over
    ``cloud`` or (M, 3) points (see :func:`arm_mask_from`); they are left out of the slices
    except near the prior's shoulders (the arm cylinders start there; the shoulders' flesh is
    torso). ``diag``: if given, filled with intermediate results (for tests and tuning).
    """
    st = settings
    p = np.asarray(cloud)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"cloud must be (N, 3), got shape {p.shape}")
    ok = _finite_rows(p)
    if not ok.all():
        p = p[ok]
        if arm_points is not None and np.asarray(arm_points).dtype == bool:
            arm_points = np.asarray(arm_points)[ok]
    if len(p) < MIN_PERSON_POINTS:
        return None
    arm = arm_mask_from(p, arm_points)
    keep = person_mask(p, st.grid_cell, near=prior.chest[:2] if prior is not None else None)
    if keep.sum() < MIN_PERSON_POINTS:
        return None
    P = np.ascontiguousarray(p[keep], dtype=np.float64)
    arm = arm[keep]
    if diag is not None:
        diag["points"] = P
    if len(P) > st.max_points:  # an even subsample is plenty for the torso's few statistics
        k = int(math.ceil(len(P) / st.max_points))
        P, arm = np.ascontiguousarray(P[::k]), np.ascontiguousarray(arm[::k])  # one specialisation
    if prior is not None and arm.any():
        a_idx = np.nonzero(arm)[0]
        A = P[a_idx]
        near_sh = np.minimum(np.sum((A - prior.right_shoulder) ** 2, axis=1),
                             np.sum((A - prior.left_shoulder) ** 2, axis=1)) < st.arm_clearance ** 2
        arm[a_idx[near_sh]] = False
    xy = P[:, :2]
    diag = {} if diag is None else diag

    # --- the head: the top of the column it is in ------------------------------------------------
    # Not the highest point: hands go above the head (issue 11). With a prior, the column around
    # the prior's head, and nothing far above the head top its height allows; without one, the
    # column over the trunk (the median XY of the person's middle, which raised or spread arms
    # do not move much).
    lean0 = prior.lean if prior is not None else 0.0
    roll0 = float(getattr(prior, "roll", 0.0)) if prior is not None and st.measure_roll else 0.0
    tilt0 = math.cos(lean0) * math.cos(roll0)  # the upper body's axis: its vertical share
    c_trunk = None
    if prior is not None and st.trunk_anchor:
        # the trunk where the prior's chest band is: the median of its points near the prior's
        # chest (arms raised leave that band to the trunk; arms down add both sides' upper arms)
        zb = float(0.5 * (prior.right_shoulder[2] + prior.left_shoulder[2]))
        f_p0 = _axes(prior.yaw, 0.0)[0][:2]
        cp = prior.chest[:2] + (zb - st.chest_band[1] - float(prior.chest[2])) * math.tan(lean0) * f_p0
        sl0 = _slice(P, arm, zb - st.chest_band[0], zb - st.chest_band[1], float(cp[0]), float(cp[1]),
                     st.max_slice_radius ** 2, True)
        if len(sl0) >= 30:
            c_trunk = np.median(xy[sl0], axis=0)
    if prior is not None:
        z_cap = math.inf
        if st.head_cap is not None and np.isfinite(prior.height):
            Hp = float(prior.height)
            z_cap = HIP_FRACTION * Hp + (1.0 - HIP_FRACTION) * Hp * tilt0 + st.head_cap
        hc = prior.head[:2] if c_trunk is None else c_trunk + (prior.head[:2] - prior.chest[:2])
        top, hxy, n_head, z_lo, z_hi = _head_column(P, float(hc[0]), float(hc[1]), True,
                                                    st.head_column_radius ** 2, st.head_radius ** 2, z_cap,
                                                    st.head_depth)
        dropped = st.lean_search and np.isfinite(prior.height) and \
            top < HIP_FRACTION * prior.height + (1.0 - HIP_FRACTION) * prior.height * tilt0 - st.lean_drop
        PH = P
        if dropped and arm.any() and np.count_nonzero(~arm) >= 100:
            # the head's top is not where it was: the tracked arms' points are not the head's
            # (bowing, the hands come near it)
            PH = np.ascontiguousarray(P[~arm])
            top, hxy, n_head, _, _ = _head_column(PH, float(hc[0]), float(hc[1]), True, st.head_column_radius ** 2,
                                                  st.head_radius ** 2, z_cap, st.head_depth)
        bent = _bent_head(P, arm, prior, top, lean0, roll0, st) if dropped else None
        if bent is not None:
            lam, hc2, cap2 = bent
            top2, hxy2, n2, _, _ = _head_column(PH, float(hc2[0]), float(hc2[1]), True, st.head_radius ** 2,
                                                st.head_radius ** 2, cap2, st.head_depth)
            if n2 >= 10 and top2 > top - 0.03:
                # bent forward (a bow): the slices below the head follow the lean the head's place
                # gives; a head that left its column (the top it found was the upper back) is
                # taken where the lean puts it
                if top2 > top + st.lean_drop:
                    top, hxy, n_head = top2, hxy2, n2
                lean0 = lam
                tilt0 = math.cos(lean0) * math.cos(roll0)
                diag["bent_lean"] = lam
    elif st.trunk_column:
        zs = P[:, 2]
        z_top = float(zs.max())
        mid = (zs > 0.35 * z_top) & (zs < 0.75 * z_top)
        cxy = np.median(P[mid, :2], axis=0) if mid.sum() >= 30 else np.median(P[:, :2], axis=0)
        top, hxy, n_head, z_lo, z_hi = _head_column(P, float(cxy[0]), float(cxy[1]), True,
                                                    st.trunk_column_radius ** 2, st.head_radius ** 2, math.inf,
                                                    st.head_depth)
    else:
        top, hxy, n_head, z_lo, z_hi = _head_column(P, 0.0, 0.0, False, 0.0, st.head_radius ** 2, math.inf,
                                                    st.head_depth)
    frozen = prior is not None and prior.dims_frozen and np.isfinite(prior.height)
    H = float(prior.height) if frozen else top / (HIP_FRACTION + (1.0 - HIP_FRACTION) * tilt0)
    if not (MIN_HEIGHT <= H <= MAX_HEIGHT) or z_hi - z_lo < 0.6:
        return None
    hip_z = HIP_FRACTION * H
    # a frozen height: what the head top is off the model is a crouch or the gait's bob
    dz = top - (hip_z + (1.0 - HIP_FRACTION) * H * tilt0) if frozen else 0.0
    dz = float(np.clip(dz, -0.08, 0.08))
    sh_up = (NECK_FRACTION - HIP_FRACTION) * H - SHOULDER_BELOW_NECK  # shoulders above the hip pivot
    drop0 = float(prior.shoulder_drop) if prior is not None and st.measure_shoulders else math.nan
    if math.isfinite(drop0):
        sh_up = (1.0 - HIP_FRACTION) * H - drop0  # the measured shoulders (below the head top)
    head_up = (HEAD_FRACTION - HIP_FRACTION) * H
    sh_z = hip_z + sh_up * tilt0 + dz
    diag.update(top=top, head_xy=hxy.copy(), n_head=n_head)

    # --- the chest's cross-section: centre and shoulder line -------------------------------------
    b_lo, b_hi = sh_z - st.chest_band[0], sh_z - st.chest_band[1]
    b_mid = 0.5 * (b_lo + b_hi)
    # the guess of the section's centre: below the head (the head leads it by the lean); the
    # head is found even when the prior lags (a walk), the section only near its centre
    f_p = _axes(prior.yaw, 0.0)[0][:2] if prior is not None else np.zeros(2)
    l_p = np.array([-f_p[1], f_p[0]])
    # the head's centre above the section's level: upright, head_up - (b_mid - hip_z); bowed, one
    # head (1 - HEAD_FRACTION of the height) below its top along the upper body's axis (the axis's
    # length overstates it by 1 / cos(lean) and put the section's guess behind the trunk)
    bowed = st.vertical_rise and lean0 > st.unlean_min
    rise = max(top - (1.0 - HEAD_FRACTION) * H * tilt0 - b_mid if bowed else head_up - (b_mid - hip_z), 0.2)
    c0 = hxy - rise * (math.tan(lean0) * f_p - math.tan(roll0) * l_p)
    # the arms are outside the torso: its innermost surface needs no arm mask (a mask from the
    # last frame, dilated, would take bites out of the chest where the arms were)
    sl = _slice(P, arm, b_lo, b_hi, float(c0[0]), float(c0[1]), st.max_slice_radius ** 2, True)
    # a horizontal slice of a trunk leaning forward is stretched along the facing by 1 / cos(lean)
    # (a bow of 45 degrees makes a trunk deeper than wide: its long axis turned the yaw 90 degrees,
    # issue 11's `call` clips): the section is fitted with its forward extent shrunk back to the
    # trunk's own cross-section, the yaws and the centre taken back to the workcell afterwards
    cl = math.cos(lean0) if prior is not None and st.unlean_section and lean0 > st.unlean_min else 1.0
    yaw_p = prior.yaw if prior is not None else 0.0
    sq = xy[sl] - c0
    ell = torso_section(_shrink(sq, f_p, cl) if cl < 1.0 else sq) if len(sl) >= 30 else None
    conf = 1.0
    yaw_conf = 1.0
    yaw_line = None
    if ell is not None:
        centre = c0 + _shrink(ell.centre, f_p, 1.0 / cl)
        major = ell.axes[0]
        yaw_e = math.atan2(-major[0], major[1]) % math.pi  # major = left: forward = left x up
        # a section that may overrule: elongated as a trunk is (not more: a corrupt one), with
        # enough inner points all round
        sound = st.overrule_aspect <= ell.aspect <= st.max_aspect and len(ell.inner) >= st.overrule_min_inner \
            and ell.coverage >= st.overrule_min_coverage
        overruled = prior is not None and sound and _line_gap(prior.yaw, yaw_e) > st.overrule_gap
        if prior is not None and not overruled:
            yaw0, span = prior.yaw % math.pi, st.prior_yaw_window
        elif ell.aspect >= st.min_aspect:
            yaw0, span = yaw_e, math.radians(24.0)
        else:
            yaw0, span = 0.5 * math.pi, 0.5 * math.pi
        diag["prior_overruled"] = overruled
        if len(ell.inner) >= 20 and (ell.aspect >= st.min_aspect or not st.round_to_strip):
            yaw_line, shift, share = sagittal_yaw(ell.inner, yaw0, span)
            if _depth_exceeds_width(ell.inner, yaw_line, 1.0 if prior is None or overruled else 1.25):
                # a section is mirror-symmetric about both its axes: the sagittal one is the short one
                yaw_line, shift, share = sagittal_yaw(ell.inner, yaw_line + 0.5 * math.pi, math.radians(12.0))
            centre = centre + _shrink(shift * np.array([-math.sin(yaw_line), math.cos(yaw_line)]), f_p, 1.0 / cl)
            conf *= float(np.clip(share / 0.6, 0.3, 1.0))
            if st.yaw_aspect > 1.0:  # 1: every section's yaw weighed alike (as before issue 11's fourth pass)
                yaw_conf = float(np.clip((ell.aspect - 1.0) / (st.yaw_aspect - 1.0), 0.2, 1.0))
            diag.update(sagittal=(yaw_line, shift, share), ellipse_yaw=yaw_e)
            if st.ellipse_aspect <= ell.aspect <= st.max_aspect and _line_gap(yaw_line, yaw_e) > st.sagittal_gap:
                # a section seen from one side mirrors best about a turned axis; an elongated
                # one's long axis is the better line then
                yaw_line = yaw_e if abs(wrap_angle(yaw_e - yaw_line)) < 0.5 * math.pi else yaw_e + math.pi
        elif ell.aspect >= st.min_aspect:
            yaw_line = yaw_e
        if yaw_line is not None and cl < 1.0:
            yaw_line = _unshrink_yaw(yaw_line, yaw_p, cl)
        conf *= float(np.clip(ell.coverage / 0.7, 0.3, 1.0))
    else:
        centre = c0.copy()
        conf *= 0.5
    diag.update(section=ell, section_centre=centre.copy())

    # --- the shoulder slice: the shoulder line where the section did not give it ----------------
    z0, z1 = sh_z - st.shoulder_band[0], sh_z + st.shoulder_band[1]
    band_all = _slice(P, arm, z0, z1, float(centre[0]), float(centre[1]), (st.max_slice_radius + 0.2) ** 2, True)
    band = _slice(P, arm, z0, z1, float(centre[0]), float(centre[1]), st.max_slice_radius ** 2, False)
    q = xy[band] - centre
    line = None
    if yaw_line is None:
        around = prior.yaw if prior is not None else None
        line = shoulder_line(q, st, around)
        if line is not None:
            yaw_line = line[0]
            conf *= float(np.clip(line[2] - 1.0, 0.2, 1.0))
        elif prior is not None:
            yaw_line = prior.yaw % math.pi
            conf *= 0.3
        else:
            return None
    diag.update(strip=line)
    yaw, _ = _choose_yaw(yaw_line, prior, centre, st)
    if prior is not None and abs(wrap_angle(yaw - prior.yaw)) > 0.5 * math.pi:
        diag["prior_overruled"] = True  # the front is not the prior's (the walking direction said so)
    f0 = np.array([math.cos(yaw), math.sin(yaw)])
    if ell is not None:
        centre = centre - st.section_bias * f0

    # --- lean: the head centre ahead of the chest's section ----------------------------------------
    if ell is not None:
        hxy_c = hxy + st.head_back_offset * f0
        lean = math.atan2(float((hxy_c - centre) @ f0), rise)
        lean = float(np.clip(lean, *st.lean_limits))
    else:
        lean = lean0  # the centre came from the head: no lean to measure
    # --- roll: the head centre beside the chest's section (as the lean, across) ------------------
    l0 = np.array([-f0[1], f0[0]])
    roll = roll0
    if ell is not None and st.measure_roll:
        # the head's centre across without the tracked arms' points (an arm raised beside the
        # head, a hand at it, are not the head: they moved the centre a bend's worth)
        zs, dh = P[:, 2], P[:, :2] - hxy
        hm = (zs > top - st.head_depth) & (zs < top - 0.02) & (np.einsum("ij,ij->i", dh, dh) < st.head_radius ** 2) & ~arm
        h_lat = float(np.mean(P[hm, :2] @ l0)) if np.count_nonzero(hm) >= 10 else float(hxy @ l0)
        lat = h_lat - float(centre @ l0)
        lead = abs(float((hxy - centre) @ f0))
        lat = math.copysign(max(abs(lat) - lead * math.tan(st.roll_yaw_sd) - st.roll_head_sd, 0.0), lat)
        roll = -math.atan2(lat * math.cos(lean), max(head_up - (b_mid - hip_z), 0.2))
        roll = float(np.clip(roll, -st.roll_limit, st.roll_limit))
    tilt = math.cos(lean) * math.cos(roll)
    if n_head < 10:
        conf *= 0.5
    # the chest: on the torso's axis through the section's centre
    chest_z = hip_z + (CHEST_FRACTION - HIP_FRACTION) * H * tilt + dz
    cxy = centre + (chest_z - b_mid) * (math.tan(lean) * f0 - math.tan(roll) * l0)
    chest = np.array([cxy[0], cxy[1], chest_z])

    # --- shoulder width: the shoulder slice's ends along the shoulder line, less the flesh -------
    if frozen and np.isfinite(prior.shoulder_width):
        sw = float(prior.shoulder_width)
    else:
        c_sh = cxy + ((NECK_FRACTION - CHEST_FRACTION) * H - SHOULDER_BELOW_NECK) * (math.sin(lean) * f0
                                                                                     - math.sin(roll) * l0)
        r_arm = prior.arm_radius if prior is not None and np.isfinite(prior.arm_radius) else ARM_RADIUS_PRIOR
        pad = st.shoulder_pad * r_arm  # the deltoid: a little thicker than the arm
        end = _shoulder_end(xy[band] - c_sh, xy[band_all] - c_sh, yaw, H, pad, st)
        diag["shoulder_end"] = end
        if end is not None:
            sw = 2.0 * (end - pad)
        else:
            sw = (prior.shoulder_width if prior is not None and np.isfinite(prior.shoulder_width)
                  else SHOULDER_WIDTH_FRACTION * H)
            conf *= 0.8
    if ell is not None:
        hw, hd = ell.semi
    else:
        hw, hd = (prior.half_width, prior.half_depth) if prior is not None else (float("nan"), float("nan"))
    if frozen:
        hw, hd = prior.half_width, prior.half_depth

    # --- shoulder height: the shoulders' top surface less the flesh above the joint --------------
    drop = drop0
    if st.measure_shoulders and not (frozen and math.isfinite(drop0)):
        c_sh = cxy + (sh_up - (CHEST_FRACTION - HIP_FRACTION) * H) * (math.sin(lean) * f0 - math.sin(roll) * l0)
        top_now = hip_z + (1.0 - HIP_FRACTION) * H * tilt + dz
        sh_top = _shoulder_top(P, c_sh, yaw, hip_z + sh_up * tilt + dz, top_now, 0.5 * sw, st, roll)
        diag["shoulder_top"] = sh_top
        if sh_top is not None:
            d = (top_now - (sh_top - st.shoulder_top_pad)) / max(tilt, 0.5)
            # a person's shoulder joints lie 0.12-0.24 H below the head top (Winter: acromion 0.818 H)
            if 0.12 * H <= d <= 0.24 * H:
                drop = d
                diag["shoulder_drop"] = d
    kw = {"shoulder_drop": drop}
    if prior is not None:
        for key in ("upper_arm", "forearm", "arm_radius", "bones_frozen"):
            kw[key] = getattr(prior, key)
    diag["roll"] = roll
    diag["yaw_confidence"] = yaw_conf
    return TorsoState.from_pose(chest, yaw, lean, H, sw, confidence=float(np.clip(conf, 0.0, 1.0)),
                                half_width=float(hw), half_depth=float(hd), dims_frozen=frozen, roll=roll,
                                yaw_confidence=yaw_conf, **kw)


def _shrink(q: np.ndarray, f: np.ndarray, k: float) -> np.ndarray:
    """Points ``q`` (..., 2) with their component along the unit ``f`` (2,) scaled by ``k``."""
    q = np.asarray(q, dtype=np.float64)
    return q + (k - 1.0) * (q @ f)[..., None] * f


def _unshrink_yaw(yaw: float, yaw_f: float, k: float) -> float:
    """The direction ``yaw`` of a plane shrunk by ``k`` along ``yaw_f`` (:func:`_shrink`) back
    in the plane itself (a line stays a line: mod pi is kept)."""
    d = yaw - yaw_f
    return yaw_f + math.atan2(math.sin(d), math.cos(d) / k)


def _bent_head(P: np.ndarray, arm: np.ndarray, prior: TorsoState, top: float, lean0: float, roll0: float,
               st: EstimatorSettings) -> tuple[float, np.ndarray, float] | None:
    """Where the head of a trunk bent further forward than ``lean0`` (the prior's lean) is, when
    the head column's ``top`` lies more than ``lean_drop`` below the top the prior's height and
    lean make: per lean from ``lean0`` on to the limit (``lean_step``), the head centre on the
    upper body's axis about the hip pivot (the prior's chest less its lean, placed along the facing
    by the median of the hips' slice), scored by the points
    (not the tracked arms') within ``lean_head_ball`` of it; the best lean beyond ``lean0``.
    Returns (lean, the head column's centre (2,), the cap on its top) or None (no drop, or the
    head not found further forward)."""
    H = float(prior.height)
    if not np.isfinite(H):
        return None
    f = _axes(prior.yaw, 0.0)[0]
    tilt0 = math.cos(lean0) * math.cos(roll0)
    hip_z = HIP_FRACTION * H
    if top >= hip_z + (1.0 - HIP_FRACTION) * H * tilt0 - st.lean_drop:
        return None
    u0 = _axes(prior.yaw, lean0)[2]
    pivot = np.asarray(prior.chest, float) - (CHEST_FRACTION - HIP_FRACTION) * H * u0
    pivot[2] = hip_z
    # the hips do not move in a bow, the track's chest and lean do (smoothed apart, they disagree
    # while the lean changes fast): the pivot's place along the facing from the hips' slice
    d = P[:, :2] - pivot[:2]
    hips = (np.abs(P[:, 2] - hip_z) < 0.05) & (np.einsum("ij,ij->i", d, d) < 0.35 ** 2)
    if np.count_nonzero(hips) >= 30:
        pivot[:2] += float(np.median(d[hips] @ f[:2])) * f[:2]
    leans = np.arange(lean0, st.lean_limits[1] + 1e-9, st.lean_step)
    if len(leans) < 2:
        return None
    rh = (HEAD_FRACTION - HIP_FRACTION) * H
    C = pivot + rh * (np.sin(leans)[:, None] * f + np.cos(leans)[:, None] * np.array([0.0, 0.0, 1.0]))
    Q = P[~arm] if arm.any() else P
    lo = C.min(axis=0) - st.lean_head_ball
    hi = C.max(axis=0) + st.lean_head_ball
    Q = Q[np.all((Q >= lo) & (Q <= hi), axis=1)]
    if len(Q) < 20:
        return None
    d2 = np.sum((Q[None, :, :] - C[:, None, :]) ** 2, axis=2)
    counts = np.count_nonzero(d2 < st.lean_head_ball ** 2, axis=1)
    k = int(np.argmax(counts))
    if k == 0 or counts[k] < 30:
        return None
    lam = float(leans[k])
    cap = hip_z + (1.0 - HIP_FRACTION) * H * math.cos(lam) + (st.head_cap if st.head_cap is not None else 0.10)
    return lam, C[k, :2].copy(), cap


def _shoulder_top(P: np.ndarray, c_sh: np.ndarray, yaw: float, sh_z: float, top: float, half_sw: float,
                  st: EstimatorSettings, roll: float = 0.0) -> float | None:
    """The height (m) of the shoulders' top surface: per side, the 97th percentile height of the
    points over the shoulder (within 9 cm of the shoulder line, 6 cm inside to 3 cm outside the
    shoulder joint ``half_sw`` from the centre ``c_sh`` (2,)), between 15 cm below ``sh_z`` and
    10 cm below the head ``top``. A side with points at the head's height is an arm raised there:
    left out. Both sides' mean, or the lower one where they differ by more than 4 cm (an arm
    lifted from the shoulder only raises it). ``roll``: the trunk's sideways bend: each side's
    top is taken back to the middle's level (half_sw sin(roll) up on the left). None without 15
    points on either side."""
    c, s = math.cos(yaw), math.sin(yaw)
    d = P[:, :2] - c_sh
    fw = d[:, 0] * c + d[:, 1] * s
    lt = -d[:, 0] * s + d[:, 1] * c
    z = P[:, 2]
    lo, hi = max(half_sw - 0.06, 0.09), half_sw + 0.03
    near = np.abs(fw) < 0.09
    tops = []
    for sign in (1.0, -1.0):
        col = near & (sign * lt > lo) & (sign * lt < hi)
        up = sign * half_sw * math.sin(roll)  # this side's shoulder above the middle's
        if np.count_nonzero(col & (z > top - 0.10) & (z < top + 0.4)) >= 5:
            continue  # an arm raised along the head
        zc = z[col & (z > sh_z + up - 0.15) & (z < top + up - 0.10)]
        if len(zc) < 15:
            continue
        tops.append(_quantile(zc, 0.97) - up)
    if not tops:
        return None
    if len(tops) == 2 and abs(tops[0] - tops[1]) > 0.04:
        return min(tops)
    return float(np.mean(tops))


def _depth_exceeds_width(pts: np.ndarray, yaw: float, factor: float = 1.0) -> bool:
    """Whether the section ``pts`` (M, 2) is deeper along ``yaw`` than ``factor`` times as wide
    across it (a torso is wider than deep: the yaw is 90 degrees off)."""
    c, s = math.cos(yaw), math.sin(yaw)
    fw = pts[:, 0] * c + pts[:, 1] * s
    lt = -pts[:, 0] * s + pts[:, 1] * c
    d = _quantile(fw, 0.95) - _quantile(fw, 0.05)
    w = _quantile(lt, 0.95) - _quantile(lt, 0.05)
    return bool(d > factor * w)


def _line_gap(a: float, b: float) -> float:
    """The angle between two lines of directions ``a`` and ``b`` (mod pi), 0..pi/2."""
    return abs(wrap_angle(2.0 * (a - b))) / 2.0


def _choose_yaw(yaw_line: float, prior: TorsoState | None, centre: np.ndarray,
                st: EstimatorSettings = DEFAULT_SETTINGS) -> tuple[float, bool]:
    """Of the two directions perpendicular to the shoulder line (``yaw_line`` mod pi): the way
    the person walks, faster than ``walking_speed`` (the prior's velocity); else the prior's
    side, if the line is within ``side_gap`` of the prior's (else the prior says nothing about
    the side: it is the one a track that turned away from the data ended on); else the side of the table
    (+X), unless the shoulder line runs within 20 degrees of X (walking along the table,
    action 6), when the side towards the station (the workcell's origin) is taken.
    Returns (yaw, whether it is ``yaw_line`` + pi)."""
    cands = (wrap_angle(yaw_line), wrap_angle(yaw_line + math.pi))
    v = np.asarray(prior.velocity[:2], float) if prior is not None else np.zeros(2)
    speed = float(np.linalg.norm(v))
    along = (math.cos(cands[0]) * v[0] + math.sin(cands[0]) * v[1]) / speed if speed > 0 else 0.0
    if speed > st.walking_speed and abs(along) > math.cos(math.radians(45.0)):
        # nobody walks backwards at that speed: the front is the way they go (whatever the
        # prior says: a first frame of somebody walking in may have put it behind)
        k = int(along < 0.0)
        return cands[k], bool(k)
    if prior is not None and _line_gap(yaw_line, prior.yaw) <= st.side_gap:
        k = int(abs(wrap_angle(cands[1] - prior.yaw)) < abs(wrap_angle(cands[0] - prior.yaw)))
        return cands[k], bool(k)
    c0, c1 = math.cos(cands[0]), math.cos(cands[1])
    to_station = -np.asarray(centre, float)
    if abs(c0) < math.sin(math.radians(20.0)) and np.linalg.norm(to_station) > 0.3:
        f0 = np.array([math.cos(cands[0]), math.sin(cands[0])])
        k = int(float(f0 @ to_station) < 0.0)
    else:
        k = int(c1 > c0)
    return cands[k], bool(k)


def _shoulder_end(q: np.ndarray, q_all: np.ndarray, yaw: float, H: float, pad: float,
                  st: EstimatorSettings) -> float | None:
    """How far the shoulders reach out from the centre between them (m, half the width across
    the shoulders' flesh), from the shoulder slice's torso points ``q`` (M, 2, relative to that
    centre; ``q_all`` the slice with the arms' points too): per side, the far end (96th
    percentile) of the strip's points along the shoulder line; both sides' mean, or the longer
    where they differ by more than 3 cm. A side whose arm leaves sideways at shoulder height
    (points run on past the end, in the strip or out of it, the arm's or not) gives nothing;
    None when no side does, or the width it makes (less ``pad`` a side) is implausible."""
    c, s = math.cos(yaw), math.sin(yaw)
    fw = q[:, 0] * c + q[:, 1] * s
    lt = (-q[:, 0] * s + q[:, 1] * c)[np.abs(fw) < st.strip_half]
    lt_all = -q_all[:, 0] * s + q_all[:, 1] * c
    max_end = 0.5 * 0.30 * H + 0.10  # broader than anybody's shoulders, plus flesh
    ends = []
    for sign in (1.0, -1.0):
        e = sign * lt
        e = e[(e > 0.05) & (e < max_end + 0.15)]
        if len(e) < 10:
            continue
        end = _quantile(e, 0.96)
        if end > max_end:
            continue  # the arm goes on sideways: no end of the shoulder here
        # an arm leaving sideways and forward leaves the strip but not the slice
        beyond = np.count_nonzero((sign * lt_all > end + 0.02) & (sign * lt_all < end + 0.25))
        if beyond > 0.1 * len(e):
            continue
        ends.append(end)
    if not ends:
        return None
    # a much shorter end is one the cameras see only edge-on (or not at all): take the longer
    half = max(ends) if len(ends) == 2 and abs(ends[0] - ends[1]) > 0.03 else float(np.mean(ends))
    if not 0.16 * H / 2.0 <= half - pad <= 0.30 * H / 2.0:
        return None
    return half
