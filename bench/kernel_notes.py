"""The speed comparisons the code's docstrings rest on, rerun. Prints JSON.

    .venv/bin/python bench/kernel_notes.py [--repeat N]

* ``bounding_rect``: ``cv2.boundingRect`` of a 512x424 mask over the whole image against inside
  a 120x160 window holding the mask (why :func:`~fivesix_tracking.detection.masks.bounding_rect`
  takes a window);
* ``knn``: the fusion's grid k-NN mean distance with the default FusionConfig's numbers (k = 4,
  a 3.75 cm cell after the 1.5 cm voxel grid, 10 cm reach) against scipy's cKDTree on the same
  cloud (why fusion has its own kernel): 40k points on the surface of a person-sized box, 2% of
  them scattered, through the voxel grid.

Medians of ``--repeat`` runs after one warm-up (numba compile / cache load), wall ms.
"""

import argparse
import json
import math
import os
import time

import cv2
import numpy as np
from scipy.spatial import cKDTree

from fivesix_tracking.detection.masks import bounding_rect
from fivesix_tracking.fusion import FusionConfig, knn_mean_distance, voxel_grid


def _median_ms(fn, repeat: int) -> float:
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return round(1000.0 * float(np.median(ts)), 4)


def _person_cloud(n: int, rng: np.random.Generator) -> np.ndarray:
    half = np.array([0.2, 0.15, 0.85])
    p = rng.uniform(-1.0, 1.0, (n, 3))
    axis = rng.integers(0, 3, n)
    p[np.arange(n), axis] = np.sign(p[np.arange(n), axis])  # onto the box's faces
    p = p * half + np.array([0.3, 0.0, 0.95])
    m = n // 50
    p[:m] += rng.uniform(-0.5, 0.5, (m, 3))
    return p


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=200)
    a = ap.parse_args()
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    mask = np.zeros((424, 512), np.uint8)
    mask[150:260, 200:300] = 255
    window = (190, 140, 120, 160)
    assert bounding_rect(mask, window) == cv2.boundingRect(mask)
    fc = FusionConfig()
    k, cell, reach = fc.outlier_k, fc.knn_cell, fc.knn_max_search_m
    cloud = np.asarray(voxel_grid(_person_cloud(40_000, rng), fc.voxel_size_m), np.float64)
    grid = knn_mean_distance(cloud, k, cell, reach)

    def tree() -> np.ndarray:
        d, _ = cKDTree(cloud).query(cloud, k=k + 1)
        return np.minimum(d[:, 1:], math.ceil(reach / cell) * cell).mean(axis=1)  # the grid's cap: whole shells

    ref = tree()
    out = {
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
        "load_average": os.getloadavg()[0],
        "bounding_rect_ms": {
            "whole_image": _median_ms(lambda: cv2.boundingRect(mask), a.repeat),
            "window": _median_ms(lambda: bounding_rect(mask, window), a.repeat),
        },
        "knn_ms": {
            "points": len(cloud), "k": k, "cell_m": cell, "reach_m": reach,
            "grid": _median_ms(lambda: knn_mean_distance(cloud, k, cell, reach), max(a.repeat // 10, 3)),
            "ckdtree": _median_ms(tree, max(a.repeat // 10, 3)),
            "max_abs_difference_m": float(np.max(np.abs(grid - ref))),
        },
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
