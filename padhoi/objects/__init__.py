"""Object library: procedural families and real meshes with collision primitives, SDF and BPS features.

Names resolve lazily (PEP 562) so importing the config class does not import trimesh/torch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "bps_features": "padhoi.objects.bps",
    "make_bps_basis": "padhoi.objects.bps",
    "ObjectsConfig": "padhoi.objects.configuration_objects",
    "ObjectAsset": "padhoi.objects.library",
    "ObjectLibrary": "padhoi.objects.library",
    "asset_from_mesh": "padhoi.objects.library",
    "build_library": "padhoi.objects.library",
    "load_library": "padhoi.objects.library",
    "write_library": "padhoi.objects.library",
    "BoxPrimitive": "padhoi.objects.primitives",
    "BoxUnionSDF": "padhoi.objects.sdf",
    "GridSDF": "padhoi.objects.sdf",
    "oriented_box_sdf": "padhoi.objects.sdf",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'padhoi.objects' has no attribute {name!r}")
