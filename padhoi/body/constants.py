"""Skeleton constants shared by every body-related module (one source of truth).

Frames: Z-up world, metres. Humanoid rest pose: standing, facing +X, left = +Y.
"""

from __future__ import annotations

# --------------------------------------------------------------------------- SMPL-22 (+2 hand joints)
SMPL_JOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "l_hip",
    "r_hip",
    "spine1",
    "l_knee",
    "r_knee",
    "spine2",
    "l_ankle",
    "r_ankle",
    "spine3",
    "l_foot",
    "r_foot",
    "neck",
    "l_collar",
    "r_collar",
    "head",
    "l_shoulder",
    "r_shoulder",
    "l_elbow",
    "r_elbow",
    "l_wrist",
    "r_wrist",
    "l_hand",
    "r_hand",  # 22/23: hand joints (CHOIS: SMPL-X middle-finger bases)
)
SMPL_PARENTS: tuple[int, ...] = (
    -1,
    0,
    0,
    0,
    1,
    2,
    3,
    4,
    5,
    6,
    7,
    8,
    9,
    9,
    9,
    12,
    13,
    14,
    16,
    17,
    18,
    19,
    20,
    21,
)
NUM_SMPL_BODY_JOINTS = 22  # joints with a rotation (pelvis + 21 local)
NUM_SMPL_JOINTS = 24  # with the two hand joints
SMPL_JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
L_WRIST, R_WRIST, L_HAND, R_HAND = 20, 21, 22, 23
ARM_JOINTS_LEFT = (13, 16, 18, 20)  # collar, shoulder, elbow, wrist
ARM_JOINTS_RIGHT = (14, 17, 19, 21)
SMPL_MIRROR: tuple[int, ...] = (
    0,
    2,
    1,
    3,
    5,
    4,
    6,
    8,
    7,
    9,
    11,
    10,
    12,
    14,
    13,
    15,
    17,
    16,
    19,
    18,
    21,
    20,
    23,
    22,
)

# --------------------------------------------------------------------------- 15-body physics humanoid
# AMP / TokenHSI lineage. Order is the MJCF body order (depth-first).
HUMANOID_BODY_NAMES: tuple[str, ...] = (
    "pelvis",
    "torso",
    "head",
    "right_upper_arm",
    "right_lower_arm",
    "right_hand",
    "left_upper_arm",
    "left_lower_arm",
    "left_hand",
    "right_thigh",
    "right_shin",
    "right_foot",
    "left_thigh",
    "left_shin",
    "left_foot",
)
HUMANOID_PARENTS: tuple[int, ...] = (-1, 0, 1, 1, 3, 4, 1, 6, 7, 0, 9, 10, 0, 12, 13)
HUMANOID_BODY_INDEX: dict[str, int] = {n: i for i, n in enumerate(HUMANOID_BODY_NAMES)}
# Body origin offsets from the parent's origin in the rest pose (metres), AMP humanoid values.
HUMANOID_OFFSETS: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.0, 0.0),
    (0.0, 0.0, 0.236151),
    (0.0, 0.0, 0.223894),
    (-0.02405, -0.18311, 0.2435),
    (0.0, 0.0, -0.274788),
    (0.0, 0.0, -0.258947),
    (-0.02405, 0.18311, 0.2435),
    (0.0, 0.0, -0.274788),
    (0.0, 0.0, -0.258947),
    (0.0, -0.084887, 0.0),
    (0.0, 0.0, -0.421546),
    (0.0, 0.0, -0.40987),
    (0.0, 0.084887, 0.0),
    (0.0, 0.0, -0.421546),
    (0.0, 0.0, -0.40987),
)
# Joint connecting each body to its parent: "free" root, "ball" 3-DoF, "hinge" 1-DoF (about local +Y).
# Knees are "ball" by default (32 actions, as the paper); `knee_dof=1` makes them hinges (28).
HUMANOID_JOINT_TYPES: tuple[str, ...] = (
    "free",
    "ball",
    "ball",
    "ball",
    "hinge",
    "fixed",
    "ball",
    "hinge",
    "fixed",
    "ball",
    "ball",
    "ball",
    "ball",
    "ball",
    "ball",
)
# Hands are welded to the lower arms (AMP humanoid has no wrist joint): "fixed" = no DoF.
HUMANOID_HAND_BODIES = (5, 8)  # right_hand, left_hand (body indices)
HUMANOID_FOOT_BODIES = (11, 14)  # right_foot, left_foot
HUMANOID_KNEE_BODIES = (10, 13)
HUMANOID_STANDING_PELVIS_HEIGHT = 0.89  # metres, pelvis origin above the floor when standing
# foot body origin (ankle) above the support surface when standing with the foot flat: pelvis height - thigh - shin
HUMANOID_ANKLE_HEIGHT = HUMANOID_STANDING_PELVIS_HEIGHT + HUMANOID_OFFSETS[10][2] + HUMANOID_OFFSETS[11][2]

# --------------------------------------------------------------------------- correspondence
# Which SMPL-22 joint each humanoid body origin corresponds to (for retargeting features/IK).
HUMANOID_TO_SMPL: tuple[int, ...] = (
    0,  # pelvis -> pelvis
    6,  # torso -> spine2 (abdomen joint height matches)
    12,  # head -> neck
    17,
    19,
    21,  # right upper arm/lower arm/hand -> r_shoulder, r_elbow, r_wrist
    16,
    18,
    20,  # left -> l_shoulder, l_elbow, l_wrist
    2,
    5,
    8,  # right thigh/shin/foot -> r_hip, r_knee, r_ankle
    1,
    4,
    7,  # left -> l_hip, l_knee, l_ankle
)
