"""A picture of one frame of a bag: per camera, depth (colour-mapped) | colour | labels."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..bag.reader import open_bag


def _depth_vis(d: np.ndarray) -> np.ndarray:
    import cv2

    v = np.clip((d.astype(np.float32) - 500.0) / 3500.0 * 255.0, 0, 255).astype(np.uint8)
    img = cv2.applyColorMap(255 - v, cv2.COLORMAP_JET)
    img[d == 0] = 0
    return img


def _label_vis(lab: np.ndarray) -> np.ndarray:
    import cv2

    img = cv2.applyColorMap((lab.astype(np.uint16) * 14 % 256).astype(np.uint8), cv2.COLORMAP_HSV)
    img[lab == 0] = 0
    return img


def mosaic(depth: list[np.ndarray], colour: list[np.ndarray], labels: list[np.ndarray]) -> np.ndarray:
    """One image of the cameras' views, a row per camera: the depth (colour-mapped), the colour and the
    labels."""
    rows = []
    for d, c, lab in zip(depth, colour, labels):
        rows.append(np.hstack([_depth_vis(d), c, _label_vis(lab)]))
    return np.vstack(rows)


def write_preview(bag: str | Path, png: str | Path, frame: int = 0) -> Path:
    """Write the mosaic of the ``frame``-th depth image of each camera (and the colour and
    labels nearest to it in time) to ``png``."""
    import cv2

    from ..bag.layout import COLOUR, DEPTH, camera_streams

    per: dict[str, dict[str, list]] = {}
    with open_bag(bag) as r:
        streams = {t: ct for t, ct in camera_streams(r.topics).items() if ct.stream in (DEPTH, COLOUR)}
        for rec in r.messages():
            parts = rec.topic.strip("/").split("/")
            ct = streams.get(rec.topic)
            if ct is not None:  # raw or compressed images (decoded by the reader)
                key = "depth" if ct.stream == DEPTH else "colour"
                per.setdefault(ct.camera, {}).setdefault(key, []).append((rec.stamp_ns, rec.payload))
            elif rec.topic.endswith("/labels"):
                per.setdefault(parts[1], {}).setdefault("labels", []).append((rec.stamp_ns, rec.payload))
    ds, cs, ls = [], [], []
    for cam in sorted(per):
        d = per[cam].get("depth", [])
        if not d:
            continue
        stamp, depth = d[min(frame, len(d) - 1)]

        def nearest(key, like):
            items = per[cam].get(key, [])
            if not items:
                return np.zeros(like, dtype=np.uint8)
            return min(items, key=lambda it: abs(it[0] - stamp))[1]

        ds.append(depth)
        cs.append(nearest("colour", depth.shape + (3,)))
        ls.append(nearest("labels", depth.shape))
    png = Path(png)
    cv2.imwrite(str(png), mosaic(ds, cs, ls))
    return png
