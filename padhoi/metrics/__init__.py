"""CHOIS metric suite (docs/paper.md#metrics): contact, penetration, motion accuracy, condition matching.

Units: distances in centimetres (inputs in metres, world frame), ratios in [0, 1], O_obj unitless.
"""

from padhoi.metrics.contact import (
    CONTACT_THRESHOLD_M,
    ContactScores,
    average_contact_scores,
    contact_scores,
    hand_contact,
    hand_signed_distance,
    sequence_contact_scores,
)
from padhoi.metrics.frames import SDFFunction, signed_distance_world, world_to_object
from padhoi.metrics.motion import (
    foot_sliding,
    hand_jpe,
    mpjpe,
    object_centroids,
    object_orientation_error,
    object_translation_error,
    root_translation_error,
    start_end_object_error,
    waypoint_xy_error,
)
from padhoi.metrics.penetration import floor_penetration, hand_penetration, hand_penetration_depths

__all__ = [
    "CONTACT_THRESHOLD_M",
    "ContactScores",
    "SDFFunction",
    "average_contact_scores",
    "contact_scores",
    "floor_penetration",
    "foot_sliding",
    "hand_contact",
    "hand_jpe",
    "hand_penetration",
    "hand_penetration_depths",
    "hand_signed_distance",
    "mpjpe",
    "object_centroids",
    "object_orientation_error",
    "object_translation_error",
    "root_translation_error",
    "sequence_contact_scores",
    "signed_distance_world",
    "start_end_object_error",
    "waypoint_xy_error",
    "world_to_object",
]
