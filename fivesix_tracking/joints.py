"""Joint names and order, the one order used everywhere (arrays, CSV columns, marker ids)."""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "chest",
    "neck",
    "head",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
)
N_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

CHEST, NECK, HEAD, R_SHOULDER, R_ELBOW, R_WRIST, L_SHOULDER, L_ELBOW, L_WRIST = range(N_JOINTS)

# The four joints the thesis tracks and scores (section 4.4).
TRACKED_JOINTS: tuple[int, ...] = (R_ELBOW, R_WRIST, L_ELBOW, L_WRIST)

# Bones as (parent, child) joint indices.
BONES: tuple[tuple[int, int], ...] = (
    (CHEST, NECK),
    (NECK, HEAD),
    (CHEST, R_SHOULDER),
    (R_SHOULDER, R_ELBOW),
    (R_ELBOW, R_WRIST),
    (CHEST, L_SHOULDER),
    (L_SHOULDER, L_ELBOW),
    (L_ELBOW, L_WRIST),
)


def xyz_columns() -> list[str]:
    """CSV column names ``chest_x, chest_y, ..., left_wrist_z`` in joint order."""
    return [f"{name}_{axis}" for name in JOINT_NAMES for axis in "xyz"]
