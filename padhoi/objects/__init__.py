"""Object library: procedural families and real meshes with collision primitives, SDF and BPS features."""

from padhoi.objects.bps import bps_features, make_bps_basis
from padhoi.objects.configuration_objects import ObjectsConfig
from padhoi.objects.library import ObjectAsset, ObjectLibrary, asset_from_mesh, build_library, load_library, write_library
from padhoi.objects.primitives import BoxPrimitive
from padhoi.objects.sdf import BoxUnionSDF, GridSDF, oriented_box_sdf

__all__ = [
    "BoxPrimitive",
    "BoxUnionSDF",
    "GridSDF",
    "ObjectAsset",
    "ObjectLibrary",
    "ObjectsConfig",
    "asset_from_mesh",
    "bps_features",
    "build_library",
    "load_library",
    "make_bps_basis",
    "oriented_box_sdf",
    "write_library",
]
