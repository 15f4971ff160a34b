"""PNG figures of an evaluation, like the thesis's (matplotlib: an optional extra, imported only
here and only when ``fivesix eval --plot`` or ``fivesix demo`` asks for figures)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .joints import BONES, JOINT_NAMES, TRACKED_JOINTS


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the install
        raise RuntimeError("figures need matplotlib: pip install matplotlib (or .[plots])") from e
    return plt


def _errors(datas, outs):
    """Per tracked joint: distances (m) of estimated-and-observed frames, from 1 s on."""
    per = {j: [] for j in TRACKED_JOINTS}
    for d, o in zip(datas, outs):
        k = o.scored & (d.gt_t - (d.gt_t[o.scored][0] if o.scored.any() else 0) >= 1.0)
        for j in TRACKED_JOINTS:
            ok = k & o.present[:, j] & d.gt_observed[:, j]
            per[j].append(np.linalg.norm(o.est[ok, j] - d.gt_joints[ok, j], axis=1))
    return {j: np.concatenate(v) if v else np.zeros(0) for j, v in per.items()}


def write_eval_plots(result: dict, datas, outs, prefix: str | Path) -> list[str]:
    """Write the figures; returns their paths. ``prefix`` 'out/eval' -> 'out/eval_curve.png', ..."""
    plt = _plt()
    prefix = str(prefix)
    if prefix.endswith(".png"):
        prefix = prefix[:-4]
    Path(prefix).parent.mkdir(parents=True, exist_ok=True)
    paths = []

    # accuracy against threshold (thesis Fig. 4.12)
    c = result["curve"]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(np.array(c["threshold_m"]) * 100, c["accuracy"], marker=".")
    ax.set_xlabel("threshold (cm)")
    ax.set_ylabel("accuracy")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.set_title(f"{result.get('profile', '')}: accuracy vs threshold")
    paths.append(f"{prefix}_curve.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # per-sequence accuracy at 10 cm (thesis Fig. 4.18)
    seq = result.get("per_sequence", {})
    if seq:
        fig, ax = plt.subplots(figsize=(max(5, 0.3 * len(seq)), 3.5))
        names = list(seq)
        ax.bar(range(len(names)), [seq[n]["accuracy_10cm"] or 0 for n in names])
        ax.set_xticks(range(len(names)), names, rotation=90, fontsize=7)
        ax.set_ylabel("accuracy @10 cm")
        ax.set_ylim(0, 1)
        paths.append(f"{prefix}_per_sequence.png")
        fig.tight_layout()
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    # per-joint mean error with 2 sd (thesis Fig. 4.20)
    err = _errors(datas, outs)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    js = list(TRACKED_JOINTS)
    means = [1000 * err[j].mean() if len(err[j]) else 0 for j in js]
    sds = [2000 * err[j].std() if len(err[j]) else 0 for j in js]
    ax.bar(range(len(js)), means, yerr=sds, capsize=4)
    ax.set_xticks(range(len(js)), [JOINT_NAMES[j] for j in js], fontsize=8)
    ax.set_ylabel("error (mm), bars: 2 sd")
    paths.append(f"{prefix}_per_joint.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # three views of one frame: fused cloud, estimate, ground truth (thesis Fig. 4.28)
    if datas and datas[0].clouds:
        d, o = datas[0], outs[0]
        idx = np.nonzero(o.scored & o.present[:, TRACKED_JOINTS[0]])[0]
        i = int(idx[len(idx) // 2]) if len(idx) else len(d.gt_t) // 2
        k = int(np.argmin(np.abs(d.set_stamps - d.gt_stamp[i])))
        fig = three_views(plt, d.clouds[k], [(d.gt_joints[i], "tab:green", "truth"),
                                             (o.est[i], "tab:orange", "estimate")],
                          title=f"{d.name} frame {i}")
        paths.append(f"{prefix}_frame.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


VIEWS = ((1, 2, "front (y-z)"), (0, 1, "top (x-y)"), (0, 2, "side (x-z)"))


def _cylinder_outline(a2: np.ndarray, b2: np.ndarray, r: float) -> np.ndarray:
    """The outline of a cylinder seen side-on in a view: the axis a2 -> b2 widened by r each side
    (a circle of radius r when the axis points at the viewer)."""
    d = b2 - a2
    n = float(np.hypot(*d))
    if n < 1e-6:
        t = np.linspace(0, 2 * np.pi, 24)
        return a2 + r * np.c_[np.cos(t), np.sin(t)]
    p = np.array([-d[1], d[0]]) / n * r
    return np.array([a2 + p, b2 + p, b2 - p, a2 - p])


def three_views(plt, cloud: np.ndarray, skeletons, *, cylinders=(), title: str = ""):
    """A figure of three orthographic views (thesis Fig. 4.28): the cloud (N, 3) in grey, each
    skeleton ``(joints (9, 3), colour, label)`` as bones and joints (NaN joints left out), and
    ``cylinders`` ``[(a, b, radius)]`` as translucent outlines."""
    from matplotlib.patches import Polygon

    cloud = np.asarray(cloud, dtype=float).reshape(-1, 3)
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.4))
    step = max(1, len(cloud) // 6000)
    for ax, (a, b, name) in zip(axes, VIEWS):
        if len(cloud):
            ax.scatter(cloud[::step, a], cloud[::step, b], s=0.3, c="0.6", rasterized=True)
        for k, (p, q, r) in enumerate(cylinders):
            p, q = np.asarray(p, float), np.asarray(q, float)
            ax.add_patch(Polygon(_cylinder_outline(p[[a, b]], q[[a, b]], float(r)), closed=True,
                                 facecolor=(0.1, 0.8, 0.2, 0.25), edgecolor=(0.1, 0.6, 0.2, 0.9), lw=1,
                                 label="arm cylinders" if k == 0 else None))
        for js_, col, lab in skeletons:
            if js_ is None:
                continue
            js_ = np.asarray(js_, dtype=float)
            for p, q in BONES:
                if np.all(np.isfinite(js_[[p, q]])):
                    ax.plot(js_[[p, q], a], js_[[p, q], b], color=col, lw=2)
            ok = np.all(np.isfinite(js_), axis=1)
            ax.scatter(js_[ok, a], js_[ok, b], s=12, color=col, label=lab)
        ax.set_aspect("equal")
        ax.set_title(name)
    axes[0].legend(loc="lower left", fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def write_snapshot(path: str | Path, cloud: np.ndarray, *, cylinders=(), estimate=None, truth=None,
                   title: str = "") -> str:
    """``fivesix demo``'s PNG: a fused cloud with the tracked cylinders, the tracker's joints and
    the ground-truth skeleton in three views; returns the path."""
    plt = _plt()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = three_views(plt, cloud, [(truth, "tab:blue", "ground truth"), (estimate, "tab:orange", "tracker")],
                      cylinders=cylinders, title=title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)
