"""Per-pixel surface labels of the ground-truth label images (``/groundtruth/<cam>/labels``)."""

NONE = 0
FLOOR = 1
WALL = 2
TABLE = 3
MANNEQUIN = 4
CUPBOARD = 5
TOOL = 6
ROBOT = 7

TORSO = 10  # torso, gown, legs
HEAD = 11  # head, hair, neck
R_UPPER_ARM = 12
R_FOREARM = 13
R_HAND = 14
L_UPPER_ARM = 15
L_FOREARM = 16
L_HAND = 17

PERSON_MIN = 10
PERSON_MAX = 17
ARM_LABELS = (R_UPPER_ARM, R_FOREARM, R_HAND, L_UPPER_ARM, L_FOREARM, L_HAND)

NAMES = {
    NONE: "none", FLOOR: "floor", WALL: "wall", TABLE: "table", MANNEQUIN: "mannequin",
    CUPBOARD: "cupboard", TOOL: "tool", ROBOT: "robot", TORSO: "torso", HEAD: "head",
    R_UPPER_ARM: "right_upper_arm", R_FOREARM: "right_forearm", R_HAND: "right_hand",
    L_UPPER_ARM: "left_upper_arm", L_FOREARM: "left_forearm", L_HAND: "left_hand",
}


def is_person(labels):
    """Boolean mask of person pixels in a label image."""
    return (labels >= PERSON_MIN) & (labels <= PERSON_MAX)
