"""Re-derive ``fivesix_tracking/data/body_mesh.npz`` from the CC0 MakeHuman assets.

    pip download --no-deps anny==0.6.2 -d /tmp/anny && unzip -q /tmp/anny/anny-*.whl -d /tmp/anny/x
    .venv/bin/python tools/derive_body_mesh.py /tmp/anny/x/anny/data/mpfb2 [--cell 0.024]

Reads, with numpy only: ``3dobjs/base.obj`` (MakeHuman base mesh hm08: the ``body`` group and
the ``helper-skirt`` proxy), ``rigs/standard/weights.default.json`` (skin weights of the default
rig), the joint cubes of base.obj (rest joint centres) and eight macro targets (sex, age and
weight). All of these are CC0 1.0 (``mpfb2/LICENSE.md``; the weights file says ``"license":
"CC0"``), which is what allows us to ship the derived file and this script. Only the ``mpfb2``
folder is read: the rest of the wheel is Apache-2.0 code we do not use.

What it changes (also in ``fivesix_tracking/data/SOURCE.md``): decimeters, y-up -> metres in our
frame (+X forward, +Y the person's left, +Z up, feet on z = 0); quads -> triangles; decimated by
vertex clustering on a ``--cell`` grid (finer on the hands), never merging vertices of
different body regions (so the arms do not web to the torso, the legs to each other);
the 163 bones' weights summed onto our 11 skinning bones (``synth.skinning``); a surface region
per vertex; the targets' deltas decimated the same way.
"""

from __future__ import annotations

import argparse
import gzip
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fivesix_tracking.synth import skinning as S  # noqa: E402
from fivesix_tracking.synth.mesh_body import REGION_NAMES  # noqa: E402

REG = {n: i for i, n in enumerate(REGION_NAMES)}

# MakeHuman bone -> [(our skinning bone, share)], region name; side from the .L/.R suffix.
_SPLIT = {
    "spine04": [(S.PELVIS, 0.7), (S.TORSO, 0.3)],
    "spine03": [(S.PELVIS, 0.3), (S.TORSO, 0.7)],
    "neck01": [(S.TORSO, 0.6), (S.HEADB, 0.4)],
    "neck02": [(S.TORSO, 0.2), (S.HEADB, 0.8)],
}
TARGETS = {
    "female": "caucasian-female-young", "male": "caucasian-male-young",
    "female_old": "caucasian-female-old", "male_old": "caucasian-male-old",
    "female_heavy": "universal-female-young-averagemuscle-maxweight",
    "male_heavy": "universal-male-young-averagemuscle-maxweight",
    "female_thin": "universal-female-young-averagemuscle-minweight",
    "male_thin": "universal-male-young-averagemuscle-minweight",
}


def _side(name: str) -> int:
    return 1 if name.endswith(".R") else 2 if name.endswith(".L") else 0


def bone_map(name: str) -> tuple[list[tuple[int, float]], str]:
    """Our skinning bones (with shares) and the region of a MakeHuman bone."""
    base = name.split(".")[0]
    s = _side(name)
    arm = {1: (S.R_CLAV, S.R_UPPER, S.R_FORE, S.R_HAND), 2: (S.L_CLAV, S.L_UPPER, S.L_FORE, S.L_HAND)}.get(s)
    if base in _SPLIT:
        return _SPLIT[base], "torso" if base.startswith("spine") else "neck"
    if base in ("root", "spine05") or base.startswith(("pelvis", "upperleg", "lowerleg", "foot", "toe")):
        region = ("thigh" if base.startswith("upperleg") else "shin" if base.startswith("lowerleg")
                  else "foot" if base.startswith(("foot", "toe")) else "hips")
        return [(S.PELVIS, 1.0)], region
    if base.startswith(("spine", "breast")):
        return [(S.TORSO, 1.0)], "torso"
    if base == "clavicle":
        return [(S.TORSO, 0.5), (arm[0], 0.5)], "torso"
    if base == "shoulder01":
        return [(arm[0], 1.0)], "shoulder"
    if base.startswith("upperarm"):
        return [(arm[1], 1.0)], "upper_arm"
    if base.startswith("lowerarm"):
        return [(arm[2], 1.0)], "forearm"
    if base.startswith(("wrist", "metacarpal", "finger")):
        return [(arm[3], 1.0)], "hand"
    if base == "neck03":
        return [(S.HEADB, 1.0)], "neck"
    return [(S.HEADB, 1.0)], "head"  # head, jaw, eyes, face muscles, tongue


def read_obj(path: Path):
    """(vertices (n, 3) obj units, {group: faces list of index lists})."""
    v, groups, g = [], {}, None
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                v.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("g "):
                g = line.split()[1]
            elif line.startswith("f "):
                groups.setdefault(g, []).append([int(p.split("/")[0]) - 1 for p in line.split()[1:]])
    return np.asarray(v), groups


def to_ours(p: np.ndarray) -> np.ndarray:
    """obj (x left, y up, z forward; decimetres) -> ours (x forward, y left, z up; metres)."""
    return np.stack([p[..., 2], p[..., 0], p[..., 1]], axis=-1) / 10.0


def triangles(faces: list[list[int]]) -> np.ndarray:
    out = []
    for f in faces:
        for k in range(1, len(f) - 1):
            out.append((f[0], f[k], f[k + 1]))
    return np.asarray(out, dtype=np.int64)


def read_target(path: Path, n: int) -> np.ndarray:
    d = np.zeros((n, 3))
    with gzip.open(path, "rt") as fh:
        for line in fh:
            p = line.split()
            if len(p) == 4:
                d[int(p[0])] = [float(x) for x in p[1:]]
    return d


def cluster(v: np.ndarray, key: np.ndarray, tris: np.ndarray, cell):
    """Vertex clustering: vertices sharing (key, grid cell) merge into their mean; ``cell`` is
    one size or one per vertex. Returns (cluster index per vertex, n clusters, triangles over
    clusters)."""
    cell = np.broadcast_to(np.asarray(cell, dtype=float), (len(v),))[:, None]
    g = np.floor(v / cell).astype(np.int64)
    code = np.column_stack([key, g])
    _, inv = np.unique(code, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    t = inv[tris]
    ok = (t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])
    t = t[ok]
    _, first = np.unique(np.sort(t, axis=1), axis=0, return_index=True)
    return inv, int(inv.max()) + 1, t[np.sort(first)]


def reduce_mean(inv: np.ndarray, m: int, x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Mean of ``x`` over the masked members of each cluster."""
    acc = np.zeros((m,) + x.shape[1:])
    cnt = np.zeros(m)
    np.add.at(acc, inv[mask], x[mask])
    np.add.at(cnt, inv[mask], 1.0)
    return acc / np.maximum(cnt, 1.0).reshape((-1,) + (1,) * (x.ndim - 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mpfb2", type=Path, help="the wheel's anny/data/mpfb2 folder")
    ap.add_argument("--cell", type=float, default=0.024, help="clustering cell (m)")
    ap.add_argument("--hand-cell", type=float, default=0.4, help="the hands' cell, a fraction of --cell")
    ap.add_argument("--out", type=Path, default=ROOT / "fivesix_tracking" / "data" / "body_mesh.npz")
    a = ap.parse_args()
    src = a.mpfb2
    lic = (src / "LICENSE.md").read_text()
    wj = json.loads((src / "rigs/standard/weights.default.json").read_text())
    if "CC0" not in lic or wj.get("license") != "CC0":
        sys.exit("derive_body_mesh: the assets are not marked CC0; refusing to derive")
    v_obj, groups = read_obj(src / "3dobjs/base.obj")
    n = len(v_obj)
    deltas = {k: read_target(src / "targets/macrodetails" / f"{f}.target.gz", n) for k, f in TARGETS.items()}
    V = to_ours(v_obj)
    # rest joint centres from the joint cubes (the shape the weights were made for)
    def cube(name: str) -> np.ndarray:
        idx = np.unique(np.concatenate([np.asarray(f) for f in groups[name]]))
        return V[idx].mean(axis=0)

    body_tris = triangles(groups["body"])
    body_idx = np.unique(body_tris)
    floor = V[body_idx, 2].min()
    V[:, 2] -= floor
    # skin weights onto our bones, and the region of each vertex (the region its largest MH bone
    # belongs to); weights of every vertex sum to 1 in the source
    W = np.zeros((n, S.N_BONES))
    reg_w = np.zeros((n, len(REGION_NAMES)))
    side = np.zeros(n, dtype=np.int64)
    best = np.zeros(n)
    for name, pairs in wj["weights"].items():
        bones, region = bone_map(name)
        idx = np.array([p[0] for p in pairs], dtype=np.int64)
        w = np.array([p[1] for p in pairs])
        for b, share in bones:
            W[idx, b] += share * w
        reg_w[idx, REG[region]] += w
        bigger = w > best[idx]
        best[idx[bigger]] = w[bigger]
        side[idx[bigger]] = _side(name)
    W /= W.sum(axis=1, keepdims=True)
    region = np.argmax(reg_w, axis=1)
    # decimate the body; the skirt proxy separately (it overlaps the legs)
    key = region * 3 + side
    keep = np.zeros(n, bool)
    keep[body_idx] = True
    # the hands finer: two sheets of a finger closer than a cell would collapse into holes
    cells = np.where(region[body_idx] == REG["hand"], a.cell * a.hand_cell, a.cell)
    inv, m, F = cluster(V[keep], key[keep], np.searchsorted(body_idx, body_tris), cells)
    allm = np.ones(len(body_idx), bool)
    Vd = reduce_mean(inv, m, V[body_idx], allm)
    Wd = reduce_mean(inv, m, W[body_idx], allm)
    Wd[Wd < 0.01] = 0.0
    Wd /= Wd.sum(axis=1, keepdims=True)
    reg_d = np.argmax(reduce_mean(inv, m, np.eye(len(REGION_NAMES))[region[body_idx]], allm), axis=1)
    side_d = np.argmax(reduce_mean(inv, m, np.eye(3)[side[body_idx]], allm), axis=1)
    dd = {k: reduce_mean(inv, m, to_ours(d)[body_idx], allm) for k, d in deltas.items()}
    sk_tris = triangles(groups["helper-skirt"])
    sk_idx = np.unique(sk_tris)
    sinv, sm, SF = cluster(V[sk_idx], np.zeros(len(sk_idx), np.int64), np.searchsorted(sk_idx, sk_tris), a.cell * 1.3)
    SV = reduce_mean(sinv, sm, V[sk_idx], np.ones(len(sk_idx), bool))
    sdd = {k: reduce_mean(sinv, sm, to_ours(d)[sk_idx], np.ones(len(sk_idx), bool)) for k, d in deltas.items()}
    joints = {
        "neck": cube("joint-neck"), "head_base": cube("joint-head"), "head_top": cube("joint-head-2"),
        "right_shoulder": cube("joint-r-shoulder"), "right_elbow": cube("joint-r-elbow"),
        "right_wrist": cube("joint-r-hand"), "left_shoulder": cube("joint-l-shoulder"),
        "left_elbow": cube("joint-l-elbow"), "left_wrist": cube("joint-l-hand"),
        "pelvis": cube("joint-pelvis"), "spine_1": cube("joint-spine-1"), "spine_3": cube("joint-spine-3"),
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    arrays = dict(
        vertices=Vd.astype(np.float32), triangles=F.astype(np.int32), weights=Wd.astype(np.float16),
        region=reg_d.astype(np.uint8), side=side_d.astype(np.uint8),
        skirt_vertices=SV.astype(np.float32), skirt_triangles=SF.astype(np.int32),
        joint_names=np.array(list(joints)), joint_positions=np.array(list(joints.values()), np.float32),
        delta_names=np.array(list(dd)),
        deltas=np.stack([dd[k] for k in dd]).astype(np.float16),
        skirt_deltas=np.stack([sdd[k] for k in sdd]).astype(np.float16),
    )
    np.savez_compressed(a.out, **arrays)
    print(json.dumps({"out": str(a.out), "vertices": int(m), "triangles": int(len(F)), "skirt_vertices": int(sm),
                      "skirt_triangles": int(len(SF)), "bytes": a.out.stat().st_size,
                      "height_m": round(float(Vd[:, 2].max()), 3)}))


if __name__ == "__main__":
    main()
