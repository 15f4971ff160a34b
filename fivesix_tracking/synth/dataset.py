"""The synthetic 5six dataset: 5 subjects x 6 actions with the frame counts of thesis Table 4.1.

:func:`sequence` builds one :class:`~.workcell.Sequence`; :func:`dataset` lists all thirty.
The seed of sequence (s, a) is derived from the dataset seed, so every sequence is
reproducible on its own.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..joints import HEAD, L_SHOULDER, R_SHOULDER

from .actions import FRAME_COUNTS, action_motion
from .subjects import SUBJECTS, make_subject
from .workcell import Sequence

ACTIONS = (1, 2, 3, 4, 5, 6)
STREET_CLOTHES_ACTION = 6


class DatasetError(ValueError):
    """An unknown subject or action, or a bad fps."""


def sequence_seed(subject: int, action: int, seed: int = 0) -> int:
    """The random seed of one sequence of the dataset: distinct for every (subject, action) of a dataset
    ``seed``."""
    return 1000 * seed + 10 * subject + action


def sequence(subject: int | None = None, action: int | None = None, *, fps: float = 5.0, seed: int | None = None,
             motion_csv: str | Path | None = None, n_frames: int | None = None) -> Sequence:
    """One sequence. With ``motion_csv`` the body follows the file (bone lengths from it) and
    ``subject``/``action`` are optional (they then choose girth and clothes)."""
    if fps <= 0:
        raise DatasetError(f"fps must be positive, got {fps}")
    if action is not None and action not in ACTIONS:
        raise DatasetError(f"unknown action {action}; the 5six actions are {ACTIONS}")
    if subject is not None and subject not in SUBJECTS:
        raise DatasetError(f"unknown subject {subject}; the 5six subjects are {sorted(SUBJECTS)}")
    if motion_csv is None:
        if subject is None or action is None:
            raise DatasetError("a built-in sequence needs both --subject and --action (or --motion CSV)")
        subj = SUBJECTS[subject]
        s = sequence_seed(subject, action) if seed is None else seed
        motion = action_motion(subj, action, fps=fps, seed=s)
        n = FRAME_COUNTS[(subject, action)] if n_frames is None else n_frames
        # the same duration at any fps: Table 4.1 counts frames at 5 Hz
        if n_frames is None:
            n = int(round(n * fps / 5.0))
        name = f"s{subject}_a{action}"
    else:
        from .motion_csv import read_motion_csv

        motion = read_motion_csv(motion_csv)
        b = np.asarray(motion.bone_lengths())  # in joints.BONES order
        j0 = motion.joints(0.0)
        base = SUBJECTS[subject] if subject is not None else SUBJECTS[1]
        height = float(j0[HEAD, 2] / 0.93)  # head centre at about 0.93 of the height
        subj = make_subject(
            base.id, height, upper_arm=0.5 * float(b[3] + b[6]), forearm=0.5 * float(b[4] + b[7]),
            shoulder_width=float(np.linalg.norm(j0[L_SHOULDER] - j0[R_SHOULDER])), girth=base.girth)
        s = 0 if seed is None else seed
        n = int(motion.duration * fps) + 1 if n_frames is None else n_frames
        name = Path(motion_csv).stem
    street = action == STREET_CLOTHES_ACTION
    return Sequence(subj, motion, n, fps=fps, street_clothes=street, seed=s, name=name,
                    meta={"subject": subject, "action": action, "fps": fps})


def dataset(fps: float = 5.0, subjects=None, actions=None, seed: int = 0) -> list[Sequence]:
    """The sequences of every subject and action given (default: all), at ``fps``, seeded by
    :func:`sequence_seed`."""
    subjects = sorted(SUBJECTS) if subjects is None else list(subjects)
    actions = list(ACTIONS) if actions is None else list(actions)
    return [sequence(s, a, fps=fps, seed=sequence_seed(s, a, seed)) for s in subjects for a in actions]


# -- the procedural motions dataset (issue 11) ------------------------------------------------------

MOTION_CLIPS = 52  # four clips of each of the 13 categories of synth.procedural
DATASETS = ("5six", "motions")


def motion_sequence(spec, fps: float = 5.0) -> Sequence:
    """A :class:`Sequence` of one procedural clip (:class:`~.procedural.ClipSpec`): the clip's own
    person, the gown (colour segmentation: the person stands in the first frame, so there is no
    empty background to learn), its duration at ``fps``."""
    from .procedural import procedural_motion

    if fps <= 0:
        raise DatasetError(f"fps must be positive, got {fps}")
    m = procedural_motion(spec)
    n = int(np.floor(m.duration * fps + 1e-9)) + 1
    return Sequence(m.subject, m, n, fps=fps, street_clothes=False, seed=spec.seed, name=m.name,
                    meta={"subject": None, "action": None, "category": m.category, "clip": m.name, "fps": fps,
                          "height": spec.height})


def motions_dataset(fps: float = 5.0, clips=None, seed: int = 0, n_clips: int = MOTION_CLIPS) -> list[Sequence]:
    """The seeded procedural motions dataset: ``n_clips`` clips (``clips``: 1-based indices of a
    subset), each a :func:`motion_sequence`. Raises DatasetError for an index out of range."""
    from .procedural import clip_specs

    specs = clip_specs(n_clips, seed)
    idx = list(range(1, n_clips + 1)) if clips is None else list(clips)
    bad = [i for i in idx if not 1 <= i <= n_clips]
    if bad:
        raise DatasetError(f"unknown clip(s) {bad}; the motions dataset has clips 1-{n_clips}")
    return [motion_sequence(specs[i - 1], fps) for i in idx]


def named_dataset(name: str, fps: float = 5.0, subjects=None, actions=None, clips=None,
                  seed: int = 0) -> list[Sequence]:
    """``--dataset NAME``: '5six' (subjects x actions) or 'motions' (clips). Raises DatasetError
    for another name."""
    if name == "5six":
        return dataset(fps=fps, subjects=subjects, actions=actions, seed=seed)
    if name == "motions":
        return motions_dataset(fps=fps, clips=clips, seed=seed)
    raise DatasetError(f"unknown dataset {name!r}; expected one of {', '.join(DATASETS)}")
