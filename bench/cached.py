"""The fused clouds of the synthetic 5six dataset, detected once and cached (.cache/fused), for
the benches that run trackers on them (table_4_2.py, seed_ablation.py)."""

import sys

from fivesix_tracking.evaluation import FusedCache, SequenceData, detect_sequence
from fivesix_tracking.synth.dataset import dataset


def cached_dataset(subjects=None, actions=None, cache_dir: str = ".cache/fused", frames: int | None = None,
                   singles: bool = True) -> list[SequenceData]:
    """SequenceData of every sequence (with each camera's own clouds when ``singles``), from the
    cache where it holds them, else detected (rendered in memory) and cached."""
    cache = FusedCache(cache_dir)
    datas = []
    for seq in dataset(subjects=subjects, actions=actions):
        if frames:
            seq.n_frames = min(seq.n_frames, frames)
        key = cache.key(seq, None, None, singles=singles)
        d = cache.load(key)
        if d is None:
            d = detect_sequence(seq, singles=singles)
            cache.save(key, d)
        datas.append(d)
        print(f"{seq.name}: {len(d.clouds)} fused sets", file=sys.stderr, flush=True)
    return datas


def cached_variants(seqs, camera_sets: list, cache_dir: str = ".cache/fused") -> list[list[SequenceData]]:
    """For each sequence, its SequenceData once per camera set of ``camera_sets`` (a list of
    camera names, or None: all), from the cache where it holds them; the missing ones detected
    with the sequence rendered once (``detect_sequence_variants``) and cached."""
    from fivesix_tracking.evaluation import detect_sequence_variants

    cache = FusedCache(cache_dir)
    out = []
    for seq in seqs:
        keys = [cache.key(seq, cams, None) for cams in camera_sets]
        got = [cache.load(k) for k in keys]
        missing = [i for i, d in enumerate(got) if d is None]
        if missing:
            fresh = detect_sequence_variants(seq, [camera_sets[i] for i in missing])
            for i, d in zip(missing, fresh):
                cache.save(keys[i], d)
                got[i] = d
        out.append(got)
        print(f"{seq.name}: {[len(d.clouds) for d in got]} fused sets", file=sys.stderr, flush=True)
    return out
