"""Body models: the SMPL-22 kinematic body and the 15-body physics humanoid skeleton.

Names resolve lazily so importing a config class does not import torch.
"""

from padhoi._lazy import lazy_exports

__getattr__, __all__ = lazy_exports(
    __name__,
    {
        "BodyConfig": "padhoi.body.configuration_body",
        "BodyModel": "padhoi.body.kinematic",
        "BodyOutput": "padhoi.body.kinematic",
        "load_body_model": "padhoi.body.kinematic",
    },
)
