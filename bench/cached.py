"""The fused clouds of the synthetic 5six dataset, detected once and cached (.cache/fused), for
the benches that run trackers on them (table_4_2.py, seed_ablation.py, default_vs_seed.py,
torso_bench.py, robustness.py)."""

import sys

from fivesix_tracking.evaluation import FusedCache, SequenceData, detect_sequence_variants
from fivesix_tracking.synth.dataset import dataset


def cached_dataset(subjects=None, actions=None, cache_dir: str = ".cache/fused", frames: int | None = None,
                   singles: bool = True, body: str | None = None, realism: str | None = None) -> list[SequenceData]:
    """SequenceData of every sequence (with each camera's own clouds when ``singles``), from the
    cache where it holds them, else detected (rendered in memory) and cached. ``body`` /
    ``realism``: the person and the sensor effects (None: the defaults, the skinned mesh and
    ``thesis``; synth.workcell.DEFAULT_BODY, synth.realism.DEFAULT_REALISM)."""
    seqs = dataset(subjects=subjects, actions=actions)
    for seq in seqs:
        if frames:
            seq.n_frames = min(seq.n_frames, frames)
        if body:
            seq.body = body
        seq.realism = realism
    return [v[0] for v in cached_variants(seqs, [None], cache_dir, singles)]


def cached_variants(seqs, camera_sets: list, cache_dir: str = ".cache/fused",
                    singles: bool = False) -> list[list[SequenceData]]:
    """For each sequence, its SequenceData once per camera set of ``camera_sets`` (a list of
    camera names, or None: all), from the cache where it holds them; the missing ones detected
    with the sequence rendered once (``detect_sequence_variants``) and cached."""
    cache = FusedCache(cache_dir)
    out = []
    for seq in seqs:
        keys = [cache.key(seq, cams, None, singles=singles) for cams in camera_sets]
        got = [cache.load(k) for k in keys]
        missing = [i for i, d in enumerate(got) if d is None]
        if missing:
            fresh = detect_sequence_variants(seq, [camera_sets[i] for i in missing], singles=singles)
            for i, d in zip(missing, fresh):
                cache.save(keys[i], d)
                got[i] = d
        out.append(got)
        print(f"{seq.name}: {[len(d.clouds) for d in got]} fused sets", file=sys.stderr, flush=True)
    return out
