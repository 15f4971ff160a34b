"""Pictures of the realism effects (synth.realism) for looking at, next to the thesis's Figs. 3.9-3.21.

    .venv/bin/python bench/realism_preview.py OUT_DIR [--subject 1 --action 4 --frame 40]

Writes PNGs: ``depth.png`` (per camera: clean depth | thesis depth | thesis - clean in mm,
+-40 mm blue..red), ``effects.png`` (one camera, each depth effect alone against clean),
``colour.png`` (clean | thesis colour, and a 3x zoom on the hands), ``clutter.png`` (a frame with
the nurse crossing, trolley and drapes), ``cloud.png`` (one camera's person points seen from
the side, clean vs thesis, as Fig. 3.21). Prints the paths as JSON.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from fivesix_tracking.synth import labels as L
from fivesix_tracking.synth.clutter import Nurse, OTHER_PERSON
from fivesix_tracking.synth.dataset import sequence
from fivesix_tracking.synth.materials import INDEX
from fivesix_tracking.synth.preview import _depth_vis
from fivesix_tracking.synth.realism import CLEAN, THESIS, Realism
from fivesix_tracking.synth.workcell import Workcell


def _diff_vis(a: np.ndarray, b: np.ndarray, lim: float = 40.0) -> np.ndarray:
    d = b.astype(np.float32) - a.astype(np.float32)
    x = np.clip((d / lim + 1.0) * 127.5, 0, 255).astype(np.uint8)
    img = cv2.applyColorMap(x, cv2.COLORMAP_JET)
    img[(a == 0) & (b == 0)] = 0
    img[(a > 0) & (b == 0)] = (255, 255, 255)  # lost in thesis: white
    return img


def _label(img: np.ndarray, text: str) -> np.ndarray:
    img = img.copy()
    cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def frame_of(seq, realism, i, nurse=None):
    wc = Workcell(seq, realism=realism)
    if nurse is not None:
        wc.nurse = nurse
    return list(wc.frames(i, i + 1))[0]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--subject", type=int, default=1)
    ap.add_argument("--action", type=int, default=4)
    ap.add_argument("--frame", type=int, default=40)
    ap.add_argument("--camera", type=int, default=1, help="camera index (0-3) of effects.png")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    seq = sequence(a.subject, a.action, n_frames=a.frame + 1)
    clean = frame_of(seq, CLEAN, a.frame)
    # the interference episode forced on for the picture (it comes and goes over a sequence)
    thesis_r = replace(THESIS, interference_off_s=1e-6, interference_on_s=(1e6, 1e6))
    thesis = frame_of(seq, thesis_r, a.frame)
    paths = {}

    rows = [np.hstack([_label(_depth_vis(c.depth), f"{c.camera} clean"), _label(_depth_vis(t.depth), "thesis"),
                       _label(_diff_vis(c.depth, t.depth), "thesis - clean (+-40 mm)")])
            for c, t in zip(clean.cameras, thesis.cameras)]
    paths["depth"] = str(out / "depth.png")
    cv2.imwrite(paths["depth"], np.vstack(rows))

    k = a.camera
    effects = {"lateral 1.6 px": Realism(lateral_sd_px=1.6), "bilateral": Realism(bilateral_gain=2.5),
               "wiggle+corners": Realism(wiggle_mm=3.0, corner_mm=(20.0, 20.0)),
               "multipath": Realism(multipath_mm=30.0), "ToF blur 20 ms": Realism(blur_window_s=0.02),
               "interference": Realism(interference_mm=15.0, interference_holes=0.06, interference_off_s=1e-6,
                                       interference_on_s=(1e6, 1e6))}
    tiles = []
    for name, R in effects.items():
        f = frame_of(seq, R, a.frame)
        tiles.append(_label(_diff_vis(clean.cameras[k].depth, f.cameras[k].depth, 20.0), name + " (+-20 mm)"))
    tiles.append(_label(_depth_vis(clean.cameras[k].depth), "clean"))
    tiles.append(_label(_depth_vis(thesis.cameras[k].depth), "thesis"))
    grid = np.vstack([np.hstack(tiles[0:4]), np.hstack(tiles[4:8])])
    paths["effects"] = str(out / "effects.png")
    cv2.imwrite(paths["effects"], grid)

    rows = []
    for c, t in zip(clean.cameras, thesis.cameras):
        hand = np.isin(c.labels, L.ARM_LABELS[2:3] + L.ARM_LABELS[5:6])
        ys, xs = np.nonzero(hand) if hand.any() else (np.array([212]), np.array([256]))
        cy, cx = int(np.median(ys)), int(np.median(xs))
        y0, x0 = max(cy - 35, 0), max(cx - 45, 0)
        zoom = lambda img: cv2.resize(img[y0:y0 + 70, x0:x0 + 90], (270, 210), interpolation=cv2.INTER_NEAREST)  # noqa: E731
        z2 = np.hstack([zoom(c.color), zoom(t.color)])
        z2 = np.pad(z2, ((0, c.color.shape[0] - z2.shape[0]), (0, 0), (0, 0)))
        rows.append(np.hstack([_label(c.color, f"{c.camera} clean"), _label(t.color, "thesis"), z2]))
    paths["colour"] = str(out / "colour.png")
    cv2.imwrite(paths["colour"], np.vstack(rows))

    nurse = Nurse(a.frame / seq.fps - 1.8, 1.0, 1.4, -1.35, 1.7, INDEX["scrubs"])
    cl = frame_of(seq, THESIS, a.frame, nurse)
    rows = [np.hstack([_label(c.color, c.camera), _depth_vis(c.depth),
                       np.where((c.labels == OTHER_PERSON)[..., None], np.uint8(255), c.color)])
            for c in cl.cameras]
    paths["clutter"] = str(out / "clutter.png")
    cv2.imwrite(paths["clutter"], np.vstack(rows))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(10, 5), sharex=True, sharey=True)
    for ax, f, name in zip(axs, (clean, thesis), ("clean", "thesis")):
        c = f.cameras[k]
        m = L.is_person(c.labels) & (c.depth > 0)
        v, u = np.nonzero(m)
        z = c.depth[m] * 1e-3
        x = (u - c.intrinsics.cx) / c.intrinsics.fx * z
        y = (v - c.intrinsics.cy) / c.intrinsics.fy * z
        ax.scatter(z, -y, s=0.3, c=x, cmap="viridis")
        ax.set_title(f"{c.camera} person pixels, side view ({name})")
        ax.set_xlabel("depth z (m)")
    axs[0].set_ylabel("-y (m)")
    paths["cloud"] = str(out / "cloud.png")
    fig.savefig(paths["cloud"], dpi=110)
    print(json.dumps(paths, indent=1))


if __name__ == "__main__":
    main()
