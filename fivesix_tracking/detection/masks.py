"""Mask morphology, the same for every segmentation mode: connected components, boxes and the
windowed (ROI) closing, opening, erosion and dilation.

Masks are uint8 0/255 images. The operations take an optional ``bbox`` (x, y, w, h; a box
holding all of the mask's pixels) and then work on that window of the image only (:func:`on_roi`),
with the same result as on the whole image: the masks of a frame are small, the image is not.
Outside the image counts as background.

Used by the colour seeds (:mod:`.colour`), the region growing (:mod:`.region_growing`), the
background subtraction (:mod:`.background`), the robot (:mod:`.robot`) and the segmenter.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from numba import njit


# -- connected components -----------------------------------------------------------------------

@njit(cache=True)
def _select_components(labels, n, min_area, n_largest, min_ratio, out):
    """Keep components (1..n-1) with area >= min_area and >= min_ratio * the largest area, and
    of those the n_largest largest (n_largest < 0 = all). Writes 255 into ``out``; returns the
    number kept."""
    H, W = labels.shape
    area = np.zeros(n, dtype=np.int64)
    for y in range(H):
        cur = 0
        run = 0
        for x in range(W):
            lab = labels[y, x]
            if lab == cur:
                run += 1
            else:
                area[cur] += run
                cur = lab
                run = 1
        area[cur] += run
    amax = 0
    for i in range(1, n):
        amax = max(amax, area[i])
    min_area = max(min_area, int(np.ceil(min_ratio * amax)))
    keep = np.zeros(n, dtype=np.bool_)
    cand = 0
    for i in range(1, n):
        if area[i] >= min_area:
            keep[i] = True
            cand += 1
    if n_largest >= 0 and cand > n_largest:
        order = np.argsort(-area[1:], kind="mergesort") + 1  # ties: lower label first
        keep[:] = False
        taken = 0
        for j in range(order.shape[0]):
            i = order[j]
            if taken >= n_largest or area[i] < min_area:
                break
            keep[i] = True
            taken += 1
        cand = taken
    if cand == 0:
        return 0
    keep[0] = False
    _paint_kept(labels, keep, out)
    return cand


@njit(cache=True)
def _paint_kept(labels, keep, out):
    """out (zero on entry) = 255 where keep[labels]: the background (label 0) is skipped (long
    runs, a well-predicted branch), a blob's pixels take a table lookup (a branch on whether its
    label is kept mispredicts along every blob's edge)."""
    lut = np.zeros(keep.shape[0], dtype=np.uint8)
    for i in range(keep.shape[0]):
        lut[i] = 255 if keep[i] else 0
    H, W = labels.shape
    for y in range(H):
        for x in range(W):
            lab = labels[y, x]
            if lab != 0:
                out[y, x] = lut[lab]


def keep_components(mask: np.ndarray, min_area: int = 0, n_largest: int = -1, connectivity: int = 8,
                    min_ratio: float = 0.0) -> np.ndarray:
    """uint8 mask (0/255) of the connected components of ``mask`` with at least ``min_area``
    pixels (and ``min_ratio`` of the largest component's), and of those only the ``n_largest``
    largest (-1 = all)."""
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    out = np.zeros(m.shape, dtype=np.uint8)
    if m.size == 0 or n_largest == 0:
        return out
    n, labels = cv2.connectedComponents(m, connectivity=connectivity, ltype=cv2.CV_32S)
    if n <= 1:
        return out
    _select_components(labels, n, int(min_area), int(n_largest), float(min_ratio), out)
    return out


# -- windows and morphology ----------------------------------------------------------------------

@lru_cache(maxsize=64)
def ellipse(size: int) -> np.ndarray:
    """The elliptic ``size`` x ``size`` structuring element (uint8), cached."""
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def on_roi(mask: np.ndarray, pad: int, fn, bbox: tuple[int, int, int, int] | None = None,
           with_origin: bool = False) -> np.ndarray:
    """Apply ``fn`` (uint8 image -> same-size uint8 image, zero outside stays zero beyond ``pad``)
    to the bounding box of ``mask`` grown by ``pad``, zero-padded as if the image continued with
    zeros; everything outside is zero. Much cheaper than full-image operations on small masks.
    ``bbox``: the bounding box if known, or any box holding all of the mask's pixels (the result
    is the same: the operation sees the zero-extended image either way; only slower).
    With ``with_origin`` fn also gets the full-image (x, y) of the sub-image's pixel (0, 0)."""
    H, W = mask.shape
    x, y, w, h = cv2.boundingRect(mask) if bbox is None else bbox
    out = np.zeros((H, W), dtype=np.uint8)
    if w == 0 or h == 0:
        return out
    x0, y0 = max(0, x - pad), max(0, y - pad)
    x1, y1 = min(W, x + w + pad), min(H, y + h + pad)
    sub = cv2.copyMakeBorder(mask[y0:y1, x0:x1], pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    r = fn(sub, (x0 - pad, y0 - pad)) if with_origin else fn(sub)
    out[y0:y1, x0:x1] = r[pad:pad + (y1 - y0), pad:pad + (x1 - x0)]
    return out


def bounding_rect(mask: np.ndarray, window: tuple[int, int, int, int] | None = None) -> tuple[int, int, int, int]:
    """cv2.boundingRect of ``mask`` (x, y, w, h; all zero if empty), looked for only inside
    ``window`` (x, y, w, h) when given, which must hold all of the mask's nonzero pixels: a
    scan of the whole image costs several times a window's (``bench/kernel_notes.py``), and most
    masks come from a known window."""
    if window is None:
        return cv2.boundingRect(mask)
    x0, y0, w, h = window
    if w <= 0 or h <= 0:
        return (0, 0, 0, 0)
    x, y, bw, bh = cv2.boundingRect(mask[y0:y0 + h, x0:x0 + w])
    return (0, 0, 0, 0) if bw == 0 else (x + x0, y + y0, bw, bh)


def grown_box(bbox: tuple[int, int, int, int], pad: int, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """The box (x, y, w, h) grown by ``pad`` on every side and clipped to the image; an empty
    box stays (0, 0, 0, 0)."""
    x, y, w, h = bbox
    if w <= 0 or h <= 0:
        return (0, 0, 0, 0)
    H, W = shape
    x0, y0 = max(0, x - pad), max(0, y - pad)
    return (x0, y0, min(W, x + w + pad) - x0, min(H, y + h + pad) - y0)


def union_box(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    """The smallest box (x, y, w, h) holding both; an empty box (w or h 0) adds nothing."""
    if a[2] <= 0 or a[3] <= 0:
        return b
    if b[2] <= 0 or b[3] <= 0:
        return a
    x0, y0 = min(a[0], b[0]), min(a[1], b[1])
    return (x0, y0, max(a[0] + a[2], b[0] + b[2]) - x0, max(a[1] + a[3], b[1] + b[3]) - y0)


def close(mask: np.ndarray, size: int, bbox: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Morphological closing (dilate then erode) with a ``size`` ellipse; 0/1 = unchanged.
    Outside the image counts as background (nothing is eroded away by the frame)."""
    if size <= 1:
        return mask
    k = ellipse(size)
    return on_roi(mask, size // 2 + 1, lambda m: cv2.morphologyEx(m, cv2.MORPH_CLOSE, k), bbox)


def open_(mask: np.ndarray, size: int, bbox: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Morphological opening with a ``size`` square (separable, cheap on full images). With
    ``bbox`` (a box holding all of the mask's pixels) only that window of the image, the box
    grown by ``size``, is opened (the same result: where the window reaches the image's border
    the border is the image's, and its other edges lie in zeros further than the square reaches)."""
    if size <= 1:
        return mask
    k = np.ones((size, size), np.uint8)
    if bbox is None:
        return cv2.morphologyEx(mask, cv2.MORPH_OPEN, k)
    out = np.zeros(mask.shape, dtype=np.uint8)
    x, y, w, h = grown_box(bbox, size, mask.shape)
    if w > 0:
        out[y:y + h, x:x + w] = cv2.morphologyEx(mask[y:y + h, x:x + w], cv2.MORPH_OPEN, k)
    return out


def erode(mask: np.ndarray, size: int, bbox: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Erosion with a ``size`` ellipse; the image border does not erode. ``bbox``: as on_roi."""
    if size <= 1:
        return mask
    k = ellipse(size)
    return on_roi(mask, size // 2 + 1,
                  lambda m: cv2.erode(m, k, borderType=cv2.BORDER_CONSTANT, borderValue=255), bbox)


def dilate(mask: np.ndarray, size: int, square: bool = False,
           bbox: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Dilation with a ``size`` ellipse (or square: separable, for large full-image masks).
    ``bbox`` (ellipse only): as on_roi."""
    if size <= 1:
        return mask
    if square:
        return cv2.dilate(mask, np.ones((size, size), np.uint8))
    k = ellipse(size)
    return on_roi(mask, size // 2 + 1, lambda m: cv2.dilate(m, k), bbox)
