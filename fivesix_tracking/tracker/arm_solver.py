"""The ``default`` tracker's arm search (issue 6; :mod:`.default_tracker` composes it): per arm
and frame, elbow hypotheses from the motion model, from the cloud (proposals) and, while the arm
is not held, from a global search; the best few elbows each root a wrist search; elbow and wrist
chosen together and refined jointly; the two arms one after the other, the first claiming its
points (:mod:`.exclusive_count`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .arm_search import DirectionLimits, distinct_top, normalise_rows, perturb, place_bones, shell_pick, sphere_directions
from .body_config import BodyConfig
from .config import TrackerConfig
from .exclusive_count import ExclusiveGrid, segment_distance
from .kinematics import SIDES
from .particle_filter import survival_diagnostic
from .shapes import Box

NOMINAL_DT = 0.2  # s: the thesis's 5 Hz; the motion noise is given per frame at this rate


@dataclass
class ArmState:
    """One arm's tracking state; directions are unit vectors in the arm frame."""

    side: str
    rng: np.random.Generator
    u_particles: np.ndarray | None = None  # (M, 3) upper-arm directions
    u_weights: np.ndarray | None = None
    f_particles: np.ndarray | None = None  # (M, 3) forearm directions
    f_weights: np.ndarray | None = None
    u: np.ndarray | None = None  # best directions
    f: np.ndarray | None = None
    u_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))  # rad/s, tangent vectors
    f_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    lost: int = 10 ** 6  # frames since the arm was last held (elbow present)
    held: int = 0  # frames the arm has been held in a row
    score: float = 0.0  # last frame's elbow + wrist inner points
    survival: tuple[float, float] = (float("nan"), float("nan"))
    sigma: tuple[float, float] = (0.05, 0.05)


@dataclass
class ArmFrame:
    """Per-frame quantities shared by both arms."""

    grid: ExclusiveGrid
    body: BodyConfig
    R: np.ndarray
    frames: dict[str, np.ndarray]
    upper_arm: float
    forearm: float
    r_u: float  # upper-arm cylinders' radius
    r_f: float  # forearms'
    dt: float
    box: Box  # no bone may pass through it (the trunk, a little narrower)
    trunk: Box


class ArmSolver:
    """The per-frame search of both arms (the module docstring): ``solve`` one arm,
    ``rescore`` its hypotheses against the claims as they are now, ``commit`` the choice to the
    arm's state, ``solve_in_order`` both arms one claiming before the other."""

    def __init__(self, config: TrackerConfig) -> None:
        self.config = c = config
        self.elbow_limits = DirectionLimits(*c.elbow_limits)
        self.wrist_limits = DirectionLimits(*c.wrist_limits)
        self._bins = c.bins if c.empty_penalty > 0 else 1  # one bin: the fast kernel
        self._global_u = self._global_dirs(self.elbow_limits, c.global_step_deg)
        self._global_f = self._global_dirs(self.wrist_limits, 1.5 * c.global_step_deg)

    @staticmethod
    def _global_dirs(limits: DirectionLimits, step_deg: float) -> np.ndarray:
        n = max(8, int(round(4.0 * math.pi / math.radians(step_deg) ** 2)))
        d = sphere_directions(n)
        return d[limits.contains(d)]

    def _score(self, counts: np.ndarray) -> np.ndarray:
        """Inner points; with ``empty_penalty`` e, less the share e of them per empty share of
        the bins along the bone (a cylinder that only grazes the cloud at one end)."""
        tot = counts.sum(axis=1).astype(np.float64)
        e = self.config.empty_penalty
        if e > 0 and counts.shape[1] > 1:
            empty = (counts < 2).sum(axis=1)
            tot *= 1.0 - e * empty / counts.shape[1]
        return tot

    @staticmethod
    def _prior(particles: np.ndarray | None, weights: np.ndarray | None, best: np.ndarray | None, vel: np.ndarray,
               dt: float, n: int, sigma: float, rng: np.random.Generator) -> np.ndarray:
        """``n`` hypotheses from last frame's particles (systematic resampling by weight); half
        carried on by the angular velocity, all diffused by ``sigma``; plus last frame's best,
        as it was and carried on."""
        if particles is None or best is None or len(particles) == 0 or n <= 0:
            return np.zeros((0, 3))
        cum = np.cumsum(weights)
        idx = np.searchsorted(cum / cum[-1], (rng.random() + np.arange(n)) / n, side="right")
        d = particles[np.minimum(idx, len(particles) - 1)]
        step = vel * dt
        moved = perturb(d[0::2], sigma, rng, step)
        still = perturb(d[1::2], sigma, rng)
        keep = normalise_rows(np.stack([best, best + step]))
        return np.concatenate([keep, moved, still])

    def _motion_prior(self, best: np.ndarray | None, vel: np.ndarray, arm: ArmState, dt: float) -> Callable:
        """A soft motion prior on bone directions: a factor in [``prior_floor``, 1] that falls
        with the angle from where the bone was or where its velocity takes it (a Gaussian of
        ``prior_sigma`` per 0.2 s, scaled like the noise), so that between two hypotheses the
        cloud explains about equally well the one nearer the track wins, while a clear
        observation far away still does (a fast move, a re-acquisition). None while lost."""
        c = self.config
        if best is None or arm.lost > 0 or c.prior_floor >= 1.0:
            return lambda d: 1.0
        refs = normalise_rows(np.stack([best, best + vel * dt]))
        sig = max(c.prior_sigma * math.sqrt(dt / NOMINAL_DT), 0.05)
        floor = c.prior_floor

        def factor(d: np.ndarray) -> np.ndarray:
            cos = np.clip((np.atleast_2d(d) @ refs.T).max(axis=1), -1.0, 1.0)
            return floor + (1.0 - floor) * np.exp(-0.5 * (np.arccos(cos) / sig) ** 2)

        return factor

    def solve(self, arm: ArmState, fr: ArmFrame, other: dict | None) -> dict:
        """One arm: elbow hypotheses, the best few each with wrist hypotheses, the best pair
        refined jointly. Reads the arm's state (draws from its generator) but does not change
        it: :meth:`_commit` does, with the result chosen."""
        c = self.config
        S = np.asarray(fr.body.shoulder(arm.side), dtype=float)
        F = fr.frames[arm.side]
        rng = arm.rng
        sigma = float(np.clip(c.sigma_el * math.sqrt(fr.dt / NOMINAL_DT), 0.02, 0.6))
        use_global = arm.lost >= c.lost_frames or arm.u is None
        grid = fr.grid
        pts, mask = grid.points, grid.mask
        Lu, Lf, r = fr.upper_arm, fr.forearm, fr.r_u
        box = fr.box
        el_lim, wr_lim, flex = self.elbow_limits, self.wrist_limits, math.radians(c.max_flexion_deg)

        # -- elbows: the motion model's, the cloud's (proposals) and, when lost, everywhere
        parts = [self._prior(arm.u_particles, arm.u_weights, arm.u, arm.u_vel, fr.dt, c.particles, sigma, rng)]
        if c.proposals:
            prop = shell_pick(pts, mask, S, Lu, rng.random((1, c.proposals)))
            parts.append(prop[np.isfinite(prop[:, 0])] @ F)  # workcell -> arm frame
        if use_global:
            parts.append(self._global_u)
        U = np.concatenate(parts)
        ok, E = place_bones(U, S, F, Lu, el_lim, box)
        if not ok.any():
            U = np.array([[0.0, 0.0, -1.0]])
            E = S + Lu * (U @ F.T)
        else:
            U, E = U[ok], E[ok]
        prior_u = self._motion_prior(arm.u, arm.u_vel, arm, fr.dt)
        prior_fw = self._motion_prior(arm.f, arm.f_vel, arm, fr.dt)
        su = self._score(grid.count(S, E, r, n_seg=self._bins, use_mask=c.exclusion)) * prior_u(U)
        picks = distinct_top(U, su, c.top_elbows, c.distinct_rad)

        # -- wrists for all picked elbows at once
        K = len(picks)
        Up, Ep = U[picks], E[picks]
        fparts, kparts = [], []
        prior_f = self._prior(arm.f_particles, arm.f_weights, arm.f, arm.f_vel, fr.dt, c.wrist_particles, sigma, rng)
        if len(prior_f):
            fparts.append(np.tile(prior_f, (K, 1)))
            kparts.append(np.repeat(np.arange(K), len(prior_f)))
        if c.proposals:
            prop = shell_pick(pts, mask, Ep, Lf, rng.random((K, c.proposals)))
            okp = np.isfinite(prop[:, 0])
            fparts.append(prop[okp] @ F)
            kparts.append(np.repeat(np.arange(K), c.proposals)[okp])
        if use_global:
            fparts.append(np.tile(self._global_f, (K, 1)))
            kparts.append(np.repeat(np.arange(K), len(self._global_f)))
        if not fparts:  # nothing to go on: the forearm hangs
            fparts.append(np.tile([[0.0, 0.0, -1.0]], (K, 1)))
            kparts.append(np.arange(K))
        Fd, kk = np.concatenate(fparts), np.concatenate(kparts)
        ok, W = place_bones(Fd, Ep[kk], F, Lf, wr_lim, box, Up[kk], flex)
        if ok.any():
            Fd, kk, W = Fd[ok], kk[ok], W[ok]
        sf = self._forearm_scores(fr, S, Ep[kk], W, other) * prior_fw(Fd)
        tot = su[picks][kk] + c.wrist_weight * sf
        j = int(np.argmax(tot))
        best_k = int(kk[j])
        u, f, total = Up[best_k].copy(), Fd[j].copy(), float(tot[j])

        # -- joint refinement: shrinking perturbations of both bones (half the elbow alone)
        n = c.refine_samples
        for r_sigma in c.refine_sigmas[: c.refine_rounds]:
            Uc = perturb(np.broadcast_to(u, (n, 3)), r_sigma, rng)
            Fc = perturb(np.broadcast_to(f, (n, 3)), r_sigma, rng)
            Fc[: n // 2] = f
            oke, Ec = place_bones(Uc, S, F, Lu, el_lim, box)
            okw, Wc = place_bones(Fc, Ec, F, Lf, wr_lim, box, Uc, flex)
            ok = oke & okw
            if not ok.any():
                continue
            Uc, Fc, Ec, Wc = Uc[ok], Fc[ok], Ec[ok], Wc[ok]
            t = self._score(grid.count(S, Ec, r, n_seg=self._bins, use_mask=c.exclusion)) * prior_u(Uc) + \
                c.wrist_weight * self._forearm_scores(fr, S, Ec, Wc, other) * prior_fw(Fc)
            i = int(np.argmax(t))
            if t[i] > total:
                total, u, f = float(t[i]), Uc[i].copy(), Fc[i].copy()
        E_best = S + Lu * (F @ u)
        W_best = E_best + Lf * (F @ f)
        # inner points of the chosen bones, as the missing test reads them
        n_u = int(grid.count(S, E_best, r, use_mask=c.exclusion)[0, 0])
        n_f = int(grid.count(E_best, W_best, fr.r_f, S, E_best, r * c.own_exclusion, use_mask=c.exclusion)[0, 0])
        present_e = n_u >= c.min_inner_points
        present_w = present_e and n_f >= c.min_wrist_points

        # particles for the next frame (see _commit): elbows weighted by their sharpened scores,
        # the wrists of the chosen elbow by theirs
        sel = kk == best_k
        return {"S": S, "E": E_best, "W": W_best, "u": u, "f": f, "n_u": n_u, "n_f": n_f, "total": total,
                "present_e": present_e, "present_w": present_w, "U": U, "Eh": E, "su": su, "Fd": Fd[sel],
                "Wh": W[sel], "sf": sf[sel],
                # the (elbow, wrist) pairs weighed, the chosen one last (for _rescore_arm)
                "pairs": (np.concatenate([Up[kk], u[None]]), np.concatenate([Fd, f[None]]),
                          np.concatenate([Ep[kk], E_best[None]]), np.concatenate([W, W_best[None]]))}

    def rescore(self, arm: ArmState, res: dict, fr: ArmFrame, other: dict | None) -> dict:
        """``res`` (of :meth:`_solve_arm`) with its (elbow, wrist) pairs weighed again against the
        grid's claims as they are now (the other order of the two arms: cheap, no new hypotheses)."""
        c = self.config
        S = res["S"]
        U, Fd, E, W = res["pairs"]
        prior_u = self._motion_prior(arm.u, arm.u_vel, arm, fr.dt)
        prior_fw = self._motion_prior(arm.f, arm.f_vel, arm, fr.dt)
        su = self._score(fr.grid.count(S, E, fr.r_u, n_seg=self._bins, use_mask=c.exclusion)) * prior_u(U)
        sf = self._forearm_scores(fr, S, E, W, other) * prior_fw(Fd)
        tot = su + c.wrist_weight * sf
        j = int(np.argmax(tot))
        n_u = int(fr.grid.count(S, E[j], fr.r_u, use_mask=c.exclusion)[0, 0])
        n_f = int(fr.grid.count(E[j], W[j], fr.r_f, S, E[j], fr.r_u * c.own_exclusion, use_mask=c.exclusion)[0, 0])
        present_e = n_u >= c.min_inner_points
        out = dict(res)
        out.update(E=E[j].copy(), W=W[j].copy(), u=U[j].copy(), f=Fd[j].copy(), n_u=n_u, n_f=n_f,
                   total=float(tot[j]), present_e=present_e, present_w=present_e and n_f >= c.min_wrist_points)
        return out

    def commit(self, arm: ArmState, res: dict, dt: float) -> None:
        """Make ``res`` (of :meth:`_solve_arm`) the arm's state: its hypotheses become the
        particles of the next frame, its bones the best, their change the angular velocity."""
        c = self.config
        su, sf = res["su"], res["sf"]
        wu = (np.maximum(su, 0.0) / max(float(su.max()), 1.0)) ** c.sharpness + 1e-6
        wf = (np.maximum(sf, 0.0) / max(float(sf.max()), 1.0)) ** c.sharpness + 1e-6
        arm.u_particles, arm.u_weights = res["U"], wu
        arm.f_particles, arm.f_weights = res["Fd"], wf
        arm.survival = (survival_diagnostic(wu), survival_diagnostic(wf))
        arm.sigma = (_spread(res["Eh"], wu, res["E"]), _spread(res["Wh"], wf, res["W"]))
        u, f, present_e = res["u"], res["f"], res["present_e"]
        # angular velocity (tangent vectors, rad/s), smoothed; none across a loss
        if arm.u is not None and arm.lost == 0 and present_e:
            for name, new in (("u", u), ("f", f)):
                v = (new - getattr(arm, name)) / dt
                v = v - new * float(v @ new)
                setattr(arm, name + "_vel", _clip_norm(0.5 * getattr(arm, name + "_vel") + 0.5 * v, c.max_angular_speed))
        else:
            arm.u_vel = np.zeros(3)
            arm.f_vel = np.zeros(3)
        arm.u, arm.f = u, f
        arm.lost = 0 if present_e else arm.lost + 1
        arm.held = arm.held + 1 if present_e else 0
        arm.score = float(res["n_u"] + res["n_f"]) if present_e else 0.0

    def _forearm_scores(self, fr: ArmFrame, S: np.ndarray, E: np.ndarray, W: np.ndarray, other: dict | None) -> np.ndarray:
        """Scores of forearms E[i] -> W[i]: their points not inside their own upper arm S -> E[i],
        less up to ``overlap_penalty`` of them when they interpenetrate the other arm's forearm."""
        c = self.config
        cnt = fr.grid.count(E, W, fr.r_f, S, E, fr.r_u * c.own_exclusion, n_seg=self._bins, use_mask=c.exclusion)
        sc = self._score(cnt)
        if other is not None and c.overlap_penalty > 0 and other["present_w"]:
            d = segment_distance(E, W, other["E"], other["W"])
            sc *= 1.0 - c.overlap_penalty * np.clip(1.0 - d / (2.0 * fr.r_f), 0.0, 1.0)
        return sc

    def solve_in_order(self, arms: dict[str, ArmState], fr: ArmFrame, order: tuple[str, str],
                       again: dict[str, dict] | None = None) -> dict[str, dict]:
        """Both arms, the first claiming the points inside its bones before the second counts.
        ``again``: results of the other order, whose hypotheses are only weighed anew."""
        c = self.config
        results: dict[str, dict] = {}
        other = None
        for side in order:
            arm = arms[side]
            res = self.solve(arm, fr, other) if again is None else self.rescore(arm, again[side], fr, other)
            results[side] = res
            if c.exclusion and len(fr.grid):
                fr.grid.mark(np.stack([res["S"], res["E"]]), np.stack([res["E"], res["W"]]),
                             np.array([fr.r_u, fr.r_f]) * c.claim_radius)
            other = res
        return results

    def arms_close(self, fr: ArmFrame, results: dict[str, dict]) -> bool:
        """Whether the forearms come within two radii (and a centimetre) of each other, or a
        forearm that close to the other arm's elbow (stacked, crossed: where the order matters)."""
        a, b = (results[s] for s in SIDES)
        d = segment_distance(np.stack([a["E"], a["E"], b["E"]]), np.stack([a["W"], a["W"], b["W"]]),
                             np.stack([b["E"], b["E"], a["E"]]), np.stack([b["W"], b["E"], a["E"]]))
        return bool(d.min() < 2.0 * fr.r_f + 0.01)


def _spread(X: np.ndarray, w: np.ndarray, centre: np.ndarray) -> float:
    """Weighted RMS distance (per axis) of hypotheses X (P, 3) around ``centre``."""
    w = np.asarray(w, float)
    if len(X) == 0 or not w.sum() > 0:
        return 0.05
    d2 = np.sum((X - centre) ** 2, axis=1)
    return float(np.sqrt(np.dot(w, d2) / w.sum() / 3.0))


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v

