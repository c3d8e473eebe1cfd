"""Body models: the SMPL-22 kinematic body and the 15-body physics humanoid skeleton."""

from padhoi.body.configuration_body import BodyConfig
from padhoi.body.kinematic import BodyModel, BodyOutput, load_body_model

__all__ = ["BodyConfig", "BodyModel", "BodyOutput", "load_body_model"]
