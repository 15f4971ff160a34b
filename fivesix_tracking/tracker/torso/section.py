"""The torso's horizontal cross-section: per angular bin around a guess of its centre the
innermost surface (arms and hands are outside the torso, so they do not move it), a robust
ellipse through it (:func:`torso_section`), and the line across which it is most
mirror-symmetric (:func:`sagittal_yaw`: a body is left-right symmetric)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _innermost(q: np.ndarray, nbins: int, band: float) -> tuple[np.ndarray, np.ndarray]:
    """The innermost surface around the origin: per point of ``q`` (M, 2), whether it lies within
    ``band`` of the smallest radius of its angular bin (``nbins`` around the origin), and per bin
    the mean (x, y) of those points and their count ((nbins, 3)). Arms and hands are outside
    the torso, so the innermost surface seen from the torso's centre is the torso's."""
    M = q.shape[0]
    rmin = np.full(nbins, 1e9)
    b = np.empty(M, dtype=np.int64)
    r = np.empty(M)
    for i in range(M):
        r[i] = math.sqrt(q[i, 0] * q[i, 0] + q[i, 1] * q[i, 1])
        k = int((math.atan2(q[i, 1], q[i, 0]) + math.pi) / (2.0 * math.pi) * nbins)
        if k >= nbins:
            k = nbins - 1
        b[i] = k
        if r[i] < rmin[k]:
            rmin[k] = r[i]
    inner = np.zeros(M, dtype=np.bool_)
    cells = np.zeros((nbins, 3))
    for i in range(M):
        k = b[i]
        if r[i] <= rmin[k] + band:
            inner[i] = True
            cells[k, 0] += q[i, 0]
            cells[k, 1] += q[i, 1]
            cells[k, 2] += 1.0
    for k in range(nbins):
        if cells[k, 2] > 0:
            cells[k, 0] /= cells[k, 2]
            cells[k, 1] /= cells[k, 2]
    return inner, cells


@nb.njit(cache=True)
def _mirror_scores(pts: np.ndarray, yaws: np.ndarray, shifts: np.ndarray, cell: float, reach: float) -> np.ndarray:
    """(len(yaws), len(shifts)): how well the points ``pts`` (M, 2, relative to the torso's
    centre) land on other points when mirrored across the sagittal line of that yaw, moved
    sideways by that shift: per point 1 on an occupied ``cell``, 2/3 next to one, 1/3 two cells
    off (a graded score, so a nearly symmetric section still has one best yaw)."""
    n = int(2.0 * reach / cell) + 5
    occ = np.zeros((n, n))
    for i in range(pts.shape[0]):
        a = int((pts[i, 0] + reach) / cell) + 2
        b = int((pts[i, 1] + reach) / cell) + 2
        if 2 <= a < n - 2 and 2 <= b < n - 2:
            for da in range(-2, 3):
                for db in range(-2, 3):
                    w = 1.0 - max(abs(da), abs(db)) / 3.0
                    if w > occ[a + da, b + db]:
                        occ[a + da, b + db] = w
    out = np.zeros((len(yaws), len(shifts)))
    for k in range(len(yaws)):
        c = math.cos(yaws[k])
        s = math.sin(yaws[k])
        c2 = c * c - s * s  # mirroring across the line at angle yaw: a reflection by 2 yaw
        s2 = 2.0 * s * c
        for m in range(len(shifts)):
            ox = -2.0 * shifts[m] * s  # the line moved sideways by the shift
            oy = 2.0 * shifts[m] * c
            acc = 0.0
            for i in range(pts.shape[0]):
                x = c2 * pts[i, 0] + s2 * pts[i, 1] + ox
                y = s2 * pts[i, 0] - c2 * pts[i, 1] + oy
                a = int((x + reach) / cell) + 2
                b = int((y + reach) / cell) + 2
                if 0 <= a < n and 0 <= b < n:
                    acc += occ[a, b]
            out[k, m] = acc
    return out


def sagittal_yaw(pts: np.ndarray, yaw0: float, span: float = math.radians(24.0), step: float = math.radians(1.0),
                 max_shift: float = 0.03, max_points: int = 200) -> tuple[float, float, float]:
    """The yaw (mod pi) whose sagittal line makes the torso's cross-section ``pts`` (M, 2, the
    innermost surface relative to its centre) most mirror-symmetric, searched within ``span`` of
    ``yaw0`` (coarse to fine, down to ``step``); also the sideways shift of that line (m) and the
    share of points with a mirror partner. The body is left-right symmetric even where the
    section is not an ellipse (the front bulges), which a fitted ellipse's axes are not robust
    to. At most ``max_points`` points are used (an even subsample)."""
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    if len(pts) > max_points:  # contiguous: one kernel specialisation, warmed up at start
        pts = np.ascontiguousarray(pts[:: int(math.ceil(len(pts) / max_points))])
    coarse = max(3.0 * step, span / 8.0)
    yaw, shift = yaw0, 0.0
    sc = None
    for st_yaw, half, st_sh, half_sh in ((coarse, span, 0.015, max_shift), (step, coarse, 0.0025, 0.0075)):
        yaws = yaw + np.arange(-half, half + 1e-9, st_yaw)
        shifts = shift + np.arange(-half_sh, half_sh + 1e-9, st_sh)
        sc = _mirror_scores(pts, yaws, shifts, 0.007, 0.45)
        prof = sc.max(axis=1)
        k = int(np.argmax(prof))
        # the plateau of equally good yaws: its middle
        best = prof[k]
        lo = k
        while lo > 0 and prof[lo - 1] >= best:
            lo -= 1
        hi = k
        while hi < len(prof) - 1 and prof[hi + 1] >= best:
            hi += 1
        yaw = 0.5 * (yaws[lo] + yaws[hi])
        if lo == hi and 0 < k < len(prof) - 1:  # a parabola through the neighbours
            a, b, c = prof[k - 1], prof[k], prof[k + 1]
            den = a - 2.0 * b + c
            if den < 0:
                yaw += float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) * st_yaw
        shift = float(shifts[int(np.argmax(sc[k]))])
    return float(yaw) % math.pi, shift, float(sc.max() / max(len(pts), 1))


@dataclass(frozen=True)
class Ellipse:
    """``centre`` (2,), ``axes`` (2, 2) rows = unit major, minor axis; ``semi`` (major, minor) m;
    ``coverage`` the share of angular bins around the centre that held torso points."""

    centre: np.ndarray
    axes: np.ndarray
    semi: tuple[float, float]
    coverage: float
    inner: np.ndarray | None = None  # (K, 2) the innermost surface's points, relative to ``centre``

    @property
    def aspect(self) -> float:
        """Semi-major over semi-minor axis (>= 1)."""
        return self.semi[0] / max(self.semi[1], 1e-9)


def _direct_ellipse(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray | None:
    """Weighted direct least-squares ellipse (Fitzgibbon, Pilu & Fisher 1999, in the numerically
    stable form of Halir & Flusser 1998): the conic (A, B, C, D, E, F), or None."""
    sw = np.sqrt(w)
    D1 = np.stack([x * x, x * y, y * y], axis=1) * sw[:, None]
    D2 = np.stack([x, y, np.ones_like(x)], axis=1) * sw[:, None]
    S1, S2, S3 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    try:
        T = -np.linalg.solve(S3, S2.T)
        M = S1 + S2 @ T
        M = np.stack([M[2] / 2.0, -M[1], M[0] / 2.0])
        _, V = np.linalg.eig(M)
    except np.linalg.LinAlgError:
        return None
    V = np.real(V)
    ok = np.nonzero(4.0 * V[0] * V[2] - V[1] ** 2 > 0)[0]
    if len(ok) == 0:
        return None
    a1 = V[:, ok[0]]
    return np.concatenate([a1, T @ a1])


def _conic_to_ellipse(c: np.ndarray):
    """Centre (2,), axes rows (major, minor) and semi-axes (2,) of a conic, or None."""
    if c[0] + c[2] < 0:
        c = -c  # the same conic, positive definite
    A, B, C, D, E, F = c
    Q = np.array([[A, B / 2.0], [B / 2.0, C]])
    try:
        centre = np.linalg.solve(2.0 * Q, -np.array([D, E]))
    except np.linalg.LinAlgError:
        return None
    k = -(F + 0.5 * (D * centre[0] + E * centre[1]))
    ev, V = np.linalg.eigh(Q)
    if not (ev[0] * k > 0 and ev[1] * k > 0):
        return None
    return centre, V.T, np.sqrt(k / ev)  # ev ascending: the first axis is the major one


def _ellipse_residual(xy: np.ndarray, centre: np.ndarray, axes: np.ndarray, semi) -> np.ndarray:
    """Approximate distance (m) of points from an ellipse: its scaled radial offset."""
    loc = (xy - centre) @ np.asarray(axes).T
    r = np.sqrt((loc[:, 0] / semi[0]) ** 2 + (loc[:, 1] / semi[1]) ** 2)
    return (r - 1.0) * np.sqrt(semi[0] * semi[1])


def fit_ellipse_reference(xy: np.ndarray, w: np.ndarray | None = None, iters: int = 3, tol: float = 0.02):
    """:func:`fit_ellipse` in plain numpy (the reference its numba kernel is tested against)."""
    xy = np.asarray(xy, dtype=np.float64)
    if len(xy) < 6:
        return None
    w = np.ones(len(xy)) if w is None else np.asarray(w, dtype=np.float64)
    m = xy.mean(axis=0)
    s = 0.2  # conditioning: metres -> about unit coordinates
    x, y = (xy[:, 0] - m[0]) / s, (xy[:, 1] - m[1]) / s
    out = None
    ww = w.copy()
    for _ in range(iters):
        conic = _direct_ellipse(x, y, ww)
        e = None if conic is None else _conic_to_ellipse(conic)
        if e is None:
            break
        c, ax, semi = e
        out = (c * s + m, ax, semi * s)
        u = _ellipse_residual(xy, out[0], ax, out[2]) / tol
        ww = w * np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
        if (ww > 0).sum() < 6:
            break
    return out


def fit_ellipse(xy: np.ndarray, w: np.ndarray | None = None, iters: int = 3, tol: float = 0.02):
    """Robust ellipse through points (M, 2): the direct least-squares fit (Fitzgibbon, Pilu &
    Fisher 1999, in the stable form of Halir & Flusser 1998), refitted with Tukey weights on the
    residual (``tol`` m: points further off get none). Returns (centre (2,), axes (2, 2) rows
    major/minor, semi (2,)) or None. A numba kernel (the fits are on a few dozen points, so numpy's
    per-call overhead would dominate); :func:`fit_ellipse_reference` is the same in numpy."""
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    if len(xy) < 6:
        return None
    w = np.ones(len(xy)) if w is None else np.ascontiguousarray(w, dtype=np.float64)
    r = _fit_ellipse_kernel(xy, w, int(iters), float(tol))
    if not r[0] > 0:
        return None
    return np.array([r[1], r[2]]), np.array([[r[3], r[4]], [-r[4], r[3]]]), np.array([r[5], r[6]])


@nb.njit(cache=True)
def _eig3_real(M):
    """Real eigenvalues (up to 3) and eigenvectors (columns) of a 3x3 real matrix; count."""
    a = -(M[0, 0] + M[1, 1] + M[2, 2])
    b = (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0] + M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]
         + M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
    c = -(M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]) - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
          + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]))
    # depressed cubic t^3 + p t + q, lambda = t - a / 3
    p = b - a * a / 3.0
    q = 2.0 * a * a * a / 27.0 - a * b / 3.0 + c
    lams = np.zeros(3)
    n = 0
    disc = q * q / 4.0 + p * p * p / 27.0
    if disc > 0:
        sq = math.sqrt(disc)
        u = -q / 2.0 + sq
        v = -q / 2.0 - sq
        lams[0] = math.copysign(abs(u) ** (1.0 / 3.0), u) + math.copysign(abs(v) ** (1.0 / 3.0), v) - a / 3.0
        n = 1
    else:
        r = math.sqrt(max(-p / 3.0, 0.0))
        if r < 1e-300:
            lams[0] = -a / 3.0
            n = 1
        else:
            phi = math.acos(max(-1.0, min(1.0, -q / (2.0 * r * r * r))))
            for k in range(3):
                lams[k] = 2.0 * r * math.cos((phi - 2.0 * math.pi * k) / 3.0) - a / 3.0
            n = 3
    vecs = np.zeros((3, 3))
    for k in range(n):
        A = M.copy()
        for i in range(3):
            A[i, i] -= lams[k]
        best = -1.0
        for i in range(3):
            j = (i + 1) % 3
            cx = A[i, 1] * A[j, 2] - A[i, 2] * A[j, 1]
            cy = A[i, 2] * A[j, 0] - A[i, 0] * A[j, 2]
            cz = A[i, 0] * A[j, 1] - A[i, 1] * A[j, 0]
            nn = cx * cx + cy * cy + cz * cz
            if nn > best:
                best = nn
                vecs[0, k], vecs[1, k], vecs[2, k] = cx, cy, cz
        nn = math.sqrt(max(best, 1e-300))
        for i in range(3):
            vecs[i, k] /= nn
    return lams, vecs, n


@nb.njit(cache=True)
def _solve3(A, b):
    """x with A x = b for a 3x3 A (Cramer's rule); ok flag."""
    det = (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
           + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))
    x = np.zeros(b.shape)
    if abs(det) < 1e-300:
        return x, False
    inv = np.empty((3, 3))
    inv[0, 0] = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    inv[0, 1] = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    inv[0, 2] = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    inv[1, 0] = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    inv[1, 1] = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    inv[1, 2] = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    inv[2, 0] = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    inv[2, 1] = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    inv[2, 2] = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    for i in range(3):
        for j in range(b.shape[1]):
            acc = 0.0
            for k in range(3):
                acc += inv[i, k] * b[k, j]
            x[i, j] = acc / det
    return x, True


@nb.njit(cache=True)
def _fit_ellipse_kernel(xy, w0, iters, tol):
    """(ok, cx, cy, major x, major y, semi major, semi minor) of :func:`fit_ellipse`."""
    out = np.zeros(7)
    n = xy.shape[0]
    mx = 0.0
    my = 0.0
    for i in range(n):
        mx += xy[i, 0]
        my += xy[i, 1]
    mx /= n
    my /= n
    s = 0.2
    w = w0.copy()
    for _ in range(iters):
        S1 = np.zeros((3, 3))
        S2 = np.zeros((3, 3))
        S3 = np.zeros((3, 3))
        cnt = 0
        for i in range(n):
            if w[i] <= 0:
                continue
            cnt += 1
            x = (xy[i, 0] - mx) / s
            y = (xy[i, 1] - my) / s
            d1 = (x * x, x * y, y * y)
            d2 = (x, y, 1.0)
            for a in range(3):
                for b in range(3):
                    S1[a, b] += w[i] * d1[a] * d1[b]
                    S2[a, b] += w[i] * d1[a] * d2[b]
                    S3[a, b] += w[i] * d2[a] * d2[b]
        if cnt < 6:
            break
        T, ok = _solve3(S3, -S2.T.copy())
        if not ok:
            break
        Mm = S1 + S2 @ T
        M = np.empty((3, 3))
        for b in range(3):
            M[0, b] = Mm[2, b] / 2.0
            M[1, b] = -Mm[1, b]
            M[2, b] = Mm[0, b] / 2.0
        lams, V, nl = _eig3_real(M)
        k = -1
        for j in range(nl):
            if 4.0 * V[0, j] * V[2, j] - V[1, j] ** 2 > 0:
                k = j
                break
        if k < 0:
            break
        A, B, C = V[0, k], V[1, k], V[2, k]
        D = T[0, 0] * A + T[0, 1] * B + T[0, 2] * C
        E = T[1, 0] * A + T[1, 1] * B + T[1, 2] * C
        F = T[2, 0] * A + T[2, 1] * B + T[2, 2] * C
        den = 4.0 * A * C - B * B
        if not den > 0:
            break
        cx = (B * E - 2.0 * C * D) / den
        cy = (B * D - 2.0 * A * E) / den
        kk = -(F + 0.5 * (D * cx + E * cy))
        # the quadratic form's eigen-decomposition (2x2 symmetric)
        tr = A + C
        df = math.sqrt((A - C) ** 2 + B * B)
        e1 = 0.5 * (tr - df)  # smaller eigenvalue: the major axis
        e2 = 0.5 * (tr + df)
        if not (e1 * kk > 0 and e2 * kk > 0):
            break
        if abs(B) > 1e-12:
            vx, vy = e1 - C, B / 2.0
        elif A <= C:
            vx, vy = 1.0, 0.0
        else:
            vx, vy = 0.0, 1.0
        nv = math.sqrt(vx * vx + vy * vy)
        vx /= nv
        vy /= nv
        a1 = math.sqrt(kk / e1) * s
        a2 = math.sqrt(kk / e2) * s
        ccx = cx * s + mx
        ccy = cy * s + my
        out[0], out[1], out[2], out[3], out[4], out[5], out[6] = 1.0, ccx, ccy, vx, vy, a1, a2
        g = math.sqrt(a1 * a2)
        alive = 0
        for i in range(n):
            dx = xy[i, 0] - ccx
            dy = xy[i, 1] - ccy
            u1 = (dx * vx + dy * vy) / a1
            u2 = (-dx * vy + dy * vx) / a2
            u = (math.sqrt(u1 * u1 + u2 * u2) - 1.0) * g / tol
            w[i] = w0[i] * (1.0 - u * u) ** 2 if abs(u) < 1.0 else 0.0
            if w[i] > 0:
                alive += 1
        if alive < 6:
            break
    return out


def torso_section(q: np.ndarray, nbins: int = 32, band: float = 0.015, min_bins: int = 10) -> Ellipse | None:
    """The torso's horizontal cross-section from a slice's points ``q`` (M, 2) relative to a
    guess of its centre (within a few cm): an ellipse through the innermost surface of each
    angular bin (:func:`_innermost`), refitted once around the new centre. None if too few bins
    hold points or no plausible ellipse (semi-axes 4-30 cm) fits."""
    q = np.ascontiguousarray(q, dtype=np.float64)
    shift = np.zeros(2)
    best = None
    for _ in range(2):
        inner, cells = _innermost(q - shift, nbins, band)
        have = cells[:, 2] > 0
        if have.sum() < min_bins:
            return best
        fit = fit_ellipse(cells[have, :2] + shift, w=np.sqrt(cells[have, 2]))
        if fit is None:
            return best
        c, ax, semi = fit
        if not (0.06 <= semi[0] <= 0.30 and 0.04 <= semi[1] <= 0.25) or np.linalg.norm(c) > 0.2:
            return best
        best = Ellipse(c, ax, (float(semi[0]), float(semi[1])), float(have.mean()), q[inner] - c)
        if np.linalg.norm(c - shift) < 0.01:
            break
        shift = c
    return best
