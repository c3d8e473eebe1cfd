"""Body models: the SMPL-22 kinematic body and the 15-body physics humanoid skeleton.

Names resolve lazily (PEP 562) so importing a config class does not import torch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "BodyConfig": "padhoi.body.configuration_body",
    "BodyModel": "padhoi.body.kinematic",
    "BodyOutput": "padhoi.body.kinematic",
    "load_body_model": "padhoi.body.kinematic",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'padhoi.body' has no attribute {name!r}")
