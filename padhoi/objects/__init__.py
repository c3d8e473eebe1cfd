"""Object library: procedural families and real meshes with collision primitives, SDF and BPS features.

Names resolve lazily so importing the config class does not import trimesh/torch.
"""

from padhoi._lazy import lazy_exports

__getattr__, __all__ = lazy_exports(
    __name__,
    {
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
    },
)
