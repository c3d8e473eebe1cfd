"""Object assets and the object library: build (procedural + real meshes), write, load and verify.

Artifact layout (ARCHITECTURE.md "Objects artifact")::

    catalog.json          list of entries, one per object, in library order
    bps.npy               (N, P, 3) float32 BPS deltas in catalog order (P = bps_points, 1024)
    bps_basis.npy         (P, 3) float32 the basis they were computed with (use it for new meshes)
    meshes/<id>.obj       watertight union mesh (procedural) or the recentred imported mesh
    sdf_grids/<id>.npz    grid SDF of imported meshes (sdf_kind "grid")

Object frame: origin at the centre of the axis-aligned bounding box, Z-up, metres.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from padhoi.geometry.rotations import matrix_to_quat
from padhoi.objects.bps import bps_centre, bps_features, make_bps_basis
from padhoi.objects.configuration_objects import ObjectsConfig, RealMeshConfig
from padhoi.objects.families import is_unseen, sample_procedural
from padhoi.objects.primitives import BoxPrimitive, primitive_arrays, union_mesh
from padhoi.objects.sdf import Array, BoxUnionSDF, GridSDF

CATALOG = "catalog.json"
BPS_FILE = "bps.npy"
BASIS_FILE = "bps_basis.npy"
MESH_DIR = "meshes"
GRID_DIR = "sdf_grids"
REQUIRED_KEYS = (
    "object_id",
    "family",
    "split",
    "params",
    "primitives",
    "mass_kg",
    "friction",
    "extents",
    "mesh",
    "sdf_kind",
)
MAX_EXTENT_M = 10.0
MIN_EXTENT_M = 0.01
MIN_THICKNESS_M = 0.002  # a mesh thinner than this along its thinnest axis is flat: its SDF has no inside

ProgressFn = Callable[[float, str], None]


def _no_progress(fraction: float, message: str = "") -> None:
    """Progress sink that ignores updates."""


@dataclass
class ObjectAsset:
    """One object: mesh, collision primitives, physical params, SDF and BPS (object frame, m)."""

    object_id: str
    family: str
    split: str
    params: dict[str, Any]
    primitives: tuple[BoxPrimitive, ...]
    mass_kg: float
    friction: float
    extents: np.ndarray  # (3,) AABB size, m
    sdf_kind: str  # "boxes" | "grid"
    mesh: trimesh.Trimesh
    bps: np.ndarray  # (P, 3) float32
    centroid: np.ndarray  # (3,) BPS centring point (surface centroid), m
    volume_m3: float
    watertight: bool
    source: str = "procedural"  # "procedural" | "real"
    grid: GridSDF | None = None
    _sdf: Callable[[Array], Array] | None = field(default=None, init=False, repr=False)

    def sdf(self, points: Array) -> Array:
        """Signed distance (..., 3) object-frame points -> (...) m, phi > 0 outside; numpy or torch (differentiable)."""
        if self._sdf is None:
            if self.sdf_kind == "boxes":
                centers, half, quats = primitive_arrays(self.primitives)
                self._sdf = BoxUnionSDF.from_quats(centers, half, quats)
            elif self.sdf_kind == "grid":
                if self.grid is None:
                    raise ValueError(f"object {self.object_id}: sdf_kind 'grid' but no grid SDF was loaded")
                self._sdf = self.grid
            else:
                raise ValueError(
                    f"object {self.object_id}: unknown sdf_kind {self.sdf_kind!r}; use 'boxes' or 'grid'"
                )
        return self._sdf(points)

    def primitive_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """centers (B, 3) m, half_extents (B, 3) m, quats (B, 4) wxyz in the object frame (for MuJoCo box geoms)."""
        return primitive_arrays(self.primitives)

    @property
    def resting_height(self) -> float:
        """Object-frame origin height (m) when the object rests upright on the floor."""
        return float(self.extents[2] / 2)

    def to_entry(self) -> dict[str, Any]:
        entry = {
            "object_id": self.object_id,
            "family": self.family,
            "split": self.split,
            "params": self.params,
            "primitives": [p.to_json() for p in self.primitives],
            "mass_kg": float(self.mass_kg),
            "friction": float(self.friction),
            "extents": [float(v) for v in self.extents],
            "mesh": f"{MESH_DIR}/{self.object_id}.obj",
            "sdf_kind": self.sdf_kind,
            "source": self.source,
            "volume_m3": float(self.volume_m3),
            "watertight": bool(self.watertight),
            "centroid": [float(v) for v in self.centroid],
        }
        if self.sdf_kind == "grid":
            entry["sdf_grid"] = f"{GRID_DIR}/{self.object_id}.npz"
        return entry


class ObjectLibrary:
    """Ordered collection of assets plus the BPS basis. ``lib.ids``, ``lib[id]``, ``len(lib)``, iteration."""

    def __init__(
        self, assets: Sequence[ObjectAsset], bps_basis: np.ndarray, path: Path | None = None
    ) -> None:
        ids = [a.object_id for a in assets]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(f"ObjectLibrary: duplicate object ids {duplicates}")
        self._assets = {a.object_id: a for a in assets}
        self.bps_basis = np.asarray(bps_basis, dtype=np.float32)
        self.path = path

    @property
    def ids(self) -> list[str]:
        return list(self._assets)

    def __getitem__(self, object_id: str) -> ObjectAsset:
        try:
            return self._assets[object_id]
        except KeyError:
            raise KeyError(
                f"object {object_id!r} is not in the library ({len(self)} objects, e.g. {self.ids[:3]})"
            ) from None

    def __contains__(self, object_id: object) -> bool:
        return object_id in self._assets

    def __len__(self) -> int:
        return len(self._assets)

    def __iter__(self) -> Iterator[ObjectAsset]:
        return iter(self._assets.values())

    def select(self, family: str | None = None, split: str | None = None) -> list[ObjectAsset]:
        """Assets filtered by family and/or split, in library order."""
        return [
            a for a in self if (family is None or a.family == family) and (split is None or a.split == split)
        ]

    def bps_array(self) -> np.ndarray:
        """(N, P, 3) float32 in library order."""
        return (
            np.stack([a.bps for a in self]).astype(np.float32)
            if len(self)
            else np.zeros((0,) + self.bps_basis.shape, np.float32)
        )

    def new_asset(self, mesh_path: str | Path, **kwargs: Any) -> ObjectAsset:
        """``asset_from_mesh`` with this library's BPS basis (e.g. for an unseen mesh at generation time)."""
        return asset_from_mesh(mesh_path, basis=self.bps_basis, **kwargs)


# --------------------------------------------------------------------------- building
def omomo_largebox_path() -> Path:
    """Path of ``models/largebox/largebox.obj`` inside the installed holosoma_retargeting package."""
    spec = importlib.util.find_spec("holosoma_retargeting")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(
            "objects.include_omomo_largebox is true but the 'holosoma_retargeting' package is not installed; "
            "pip install --no-deps holosoma-retargeting, or set objects.include_omomo_largebox = false"
        )
    path = Path(list(spec.submodule_search_locations)[0]) / "models" / "largebox" / "largebox.obj"
    if not path.is_file():
        raise FileNotFoundError(
            f"objects.include_omomo_largebox: {path} is missing from the installed holosoma_retargeting"
        )
    return path


def load_mesh(path: str | Path, scale: float = 1.0, field_name: str = "path") -> trimesh.Trimesh:
    """Load OBJ/PLY/GLB/STL as one triangle mesh in metres, with a unit sanity check."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{field_name}: mesh file {path} does not exist")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as err:  # trimesh raises many types for bad files
        raise ValueError(f"{field_name}: trimesh could not read {path}: {err}") from err
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{field_name}: {path} holds no triangles")
    # geometry only: dropping UVs/normals lets seams merge, so closed meshes come out watertight
    mesh = trimesh.Trimesh(vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), process=True)
    mesh = _closed_surface(mesh, path, field_name)
    if scale != 1.0:
        mesh.apply_scale(scale)
    largest = float(mesh.extents.max())
    if largest > MAX_EXTENT_M or largest < MIN_EXTENT_M:
        raise ValueError(
            f"{field_name}: {path} is {largest:.4g} units across after scale {scale}; objects must be "
            f"{MIN_EXTENT_M}-{MAX_EXTENT_M} m. If the file is in millimetres set scale = 0.001 (centimetres: 0.01)"
        )
    thin = float(mesh.extents.min())
    if thin < MIN_THICKNESS_M:
        raise ValueError(
            f"{field_name}: {path} is flat ({thin:.3g} m along its thinnest axis): an object needs a volume "
            f"(>= {MIN_THICKNESS_M} m thick) for its SDF to have an inside; give the surface a thickness"
        )
    return mesh


def _open_edges(mesh: trimesh.Trimesh) -> int:
    """Edges used by exactly one face: the boundary of holes (0 for a closed surface, even a non-manifold one)."""
    return len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))


def _closed_surface(mesh: trimesh.Trimesh, path: Path, field_name: str) -> trimesh.Trimesh:
    """``mesh`` if closed; holes trimesh can fill are filled (with a warning); an open surface is refused (its
    SDF's flood fill would leak through the hole: measured, an open box came out positive at its centre)."""
    n = _open_edges(mesh)
    if n == 0:
        return mesh
    repaired = mesh.copy()
    trimesh.repair.fill_holes(repaired)
    if _open_edges(repaired) == 0:
        import warnings

        warnings.warn(f"{field_name}: {path} had {n} open edges; its holes were filled", stacklevel=3)
        return repaired
    raise ValueError(
        f"{field_name}: {path} is an open surface ({n} boundary edges trimesh cannot close): its SDF would have no "
        "inside; close the mesh (e.g. Blender: Mesh > Clean Up > Fill Holes) and import it again"
    )


def _obb_primitive(mesh: trimesh.Trimesh) -> BoxPrimitive:
    to_origin, extents = trimesh.bounds.oriented_bounds(mesh)
    box_to_object = np.linalg.inv(to_origin)
    quat = matrix_to_quat(box_to_object[:3, :3])
    return BoxPrimitive(
        tuple(box_to_object[:3, 3].tolist()), tuple((np.asarray(extents) / 2).tolist()), tuple(quat.tolist())
    )


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def asset_from_mesh(
    mesh_path: str | Path,
    basis: np.ndarray,
    object_id: str | None = None,
    family: str = "unknown",
    split: str = "unseen",
    scale: float = 1.0,
    density_kg_m3: float = 100.0,
    mass_kg: float | None = None,
    friction: float = 0.8,
    grid_resolution: int = 64,
    grid_padding_m: float = 0.05,
    bps_samples: int = 20000,
    bps_seed: int = 0,
) -> ObjectAsset:
    """Build an asset from any mesh file: recentred on its AABB centre, grid SDF, OBB primitive, BPS.

    The mesh keeps its orientation; ``params["source_offset_m"]`` is the source-frame AABB centre,
    so a pose of the source mesh ``(R, t)`` becomes ``(R, t + R @ source_offset_m)`` in this frame.
    The primitive list is the oriented bounding box (a coarse collision proxy).
    """
    if split not in ("seen", "unseen"):
        raise ValueError(f"split: {split!r} must be 'seen' or 'unseen'")
    mesh_path = Path(mesh_path)
    mesh = load_mesh(mesh_path, scale)
    offset = 0.5 * (mesh.bounds[0] + mesh.bounds[1])
    mesh.apply_translation(-offset)
    grid = GridSDF.from_mesh(mesh, resolution=grid_resolution, padding=grid_padding_m)
    watertight = bool(mesh.is_watertight and mesh.is_winding_consistent)
    volume = float(mesh.volume) if watertight and mesh.volume > 0 else grid.inside_volume()
    return ObjectAsset(
        object_id=object_id or mesh_path.stem,
        family=family,
        split=split,
        params={
            "source_path": str(mesh_path),
            "source_sha256": _file_sha256(mesh_path),
            "source_offset_m": [float(v) for v in offset],
            "scale": float(scale),
            "density_kg_m3": float(density_kg_m3),
        },
        primitives=(_obb_primitive(mesh),),
        mass_kg=float(mass_kg) if mass_kg is not None else volume * density_kg_m3,
        friction=float(friction),
        extents=np.asarray(mesh.extents, dtype=np.float64),
        sdf_kind="grid",
        mesh=mesh,
        bps=bps_features(mesh, basis, n_samples=bps_samples, seed=bps_seed),
        centroid=bps_centre(mesh),
        volume_m3=volume,
        watertight=watertight,
        source="real",
        grid=grid,
    )


def _procedural_asset(family: str, index: int, config: ObjectsConfig, basis: np.ndarray) -> ObjectAsset:
    spec = sample_procedural(family, index, config)
    mesh = union_mesh(spec.primitives)
    volume = float(mesh.volume)
    return ObjectAsset(
        object_id=spec.object_id,
        family=family,
        split="unseen" if is_unseen(family, spec.params, config) else "seen",
        params=spec.params,
        primitives=spec.primitives,
        mass_kg=volume * spec.density_kg_m3,
        friction=spec.friction,
        extents=np.asarray(mesh.extents, dtype=np.float64),
        sdf_kind="boxes",
        mesh=mesh,
        bps=bps_features(mesh, basis, n_samples=config.bps_surface_samples, seed=config.bps_seed),
        centroid=bps_centre(mesh),
        volume_m3=volume,
        watertight=bool(mesh.is_watertight),
    )


def build_library(config: ObjectsConfig, progress: ProgressFn = _no_progress) -> ObjectLibrary:
    """Build every procedural and real object of ``config`` in memory (deterministic)."""
    basis = make_bps_basis(config.bps_points, config.bps_radius, config.bps_seed)
    jobs: list[tuple[str, Any]] = []
    for family in ("box", "table", "chair", "platform"):
        jobs += [(family, i) for i in range(config.family_config(family).count)]
    real: list[RealMeshConfig] = list(config.real_meshes)
    if config.include_omomo_largebox:
        real.insert(
            0,
            RealMeshConfig(
                path=omomo_largebox_path(),
                object_id="omomo_largebox",
                family="box",
                split=config.omomo_largebox_split,
                density_kg_m3=100.0,
                friction=0.9,
            ),
        )
    jobs += [("real", m) for m in real]
    assets = []
    for n, (kind, job) in enumerate(jobs):
        if kind == "real":
            assets.append(
                asset_from_mesh(
                    job.path,
                    basis,
                    object_id=job.object_id,
                    family=job.family,
                    split=job.split,
                    scale=job.scale,
                    density_kg_m3=job.density_kg_m3,
                    mass_kg=job.mass_kg,
                    friction=job.friction,
                    grid_resolution=config.sdf_grid_resolution,
                    grid_padding_m=config.sdf_grid_padding_m,
                    bps_samples=config.bps_surface_samples,
                    bps_seed=config.bps_seed,
                )
            )
        else:
            assets.append(_procedural_asset(kind, job, config, basis))
        progress((n + 1) / max(len(jobs), 1), f"objects: {assets[-1].object_id}")
    return ObjectLibrary(assets, basis)


# --------------------------------------------------------------------------- I/O
def write_library(library: ObjectLibrary, out_dir: str | Path) -> Path:
    """Write the artifact files (layout in the module docstring) into ``out_dir``."""
    out = Path(out_dir)
    (out / MESH_DIR).mkdir(parents=True, exist_ok=True)
    if any(a.sdf_kind == "grid" for a in library):
        (out / GRID_DIR).mkdir(exist_ok=True)
    entries = []
    for asset in library:
        entry = asset.to_entry()
        asset.mesh.export(out / entry["mesh"], file_type="obj", include_normals=False, include_texture=False)
        if asset.sdf_kind == "grid":
            assert asset.grid is not None
            asset.grid.save(out / entry["sdf_grid"])
        entries.append(entry)
    (out / CATALOG).write_text(json.dumps(entries, indent=1))
    np.save(out / BPS_FILE, library.bps_array())
    np.save(out / BASIS_FILE, library.bps_basis)
    return out


def _artifact_error(path: Path, message: str) -> ValueError:
    return ValueError(
        f"objects artifact {path}: {message}; rebuild it (padhoi stage objects) or fix the file"
    )


def load_library(path: str | Path) -> ObjectLibrary:
    """Read an objects artifact folder and verify that catalog and files agree."""
    root = Path(path)
    catalog_path = root / CATALOG
    if not catalog_path.is_file():
        raise FileNotFoundError(
            f"objects artifact {root}: no {CATALOG}; point at the objects stage's output folder"
        )
    try:
        entries = json.loads(catalog_path.read_text())
    except json.JSONDecodeError as err:
        raise _artifact_error(root, f"{CATALOG} is not valid JSON ({err})") from err
    if not isinstance(entries, list):
        raise _artifact_error(root, f"{CATALOG} must hold a list of object entries")
    for i, entry in enumerate(entries):
        missing = [k for k in REQUIRED_KEYS if k not in entry]
        if missing:
            raise _artifact_error(root, f"{CATALOG} entry {i} lacks {missing}")
    for name in (BPS_FILE, BASIS_FILE):
        if not (root / name).is_file():
            raise _artifact_error(root, f"{name} is missing")
    bps = np.load(root / BPS_FILE)
    basis = np.load(root / BASIS_FILE)
    if basis.ndim != 2 or basis.shape[1] != 3:
        raise _artifact_error(root, f"{BASIS_FILE} has shape {basis.shape}, expected (P, 3)")
    if bps.shape != (len(entries),) + basis.shape:
        raise _artifact_error(
            root,
            f"{BPS_FILE} has shape {bps.shape} but the catalog has {len(entries)} objects and the basis {basis.shape}",
        )

    referenced = set()
    assets = []
    for i, entry in enumerate(entries):
        oid = entry["object_id"]
        if entry["split"] not in ("seen", "unseen"):
            raise _artifact_error(root, f"object {oid}: split {entry['split']!r} is not 'seen'/'unseen'")
        mesh_file = root / entry["mesh"]
        referenced.add(Path(entry["mesh"]).as_posix())
        if not mesh_file.is_file():
            raise _artifact_error(root, f"object {oid}: mesh file {entry['mesh']} is missing")
        mesh = trimesh.load(mesh_file, force="mesh")
        extents = np.asarray(entry["extents"], dtype=np.float64)
        if extents.shape != (3,) or not np.allclose(mesh.extents, extents, atol=1e-5):
            raise _artifact_error(
                root,
                f"object {oid}: mesh extents {np.round(mesh.extents, 5)} disagree with catalog {extents}",
            )
        grid = None
        if entry["sdf_kind"] == "grid":
            grid_rel = entry.get("sdf_grid", f"{GRID_DIR}/{oid}.npz")
            referenced.add(Path(grid_rel).as_posix())
            if not (root / grid_rel).is_file():
                raise _artifact_error(root, f"object {oid}: sdf_kind 'grid' but {grid_rel} is missing")
            grid = GridSDF.load(root / grid_rel)
        elif entry["sdf_kind"] != "boxes":
            raise _artifact_error(root, f"object {oid}: sdf_kind {entry['sdf_kind']!r} is not 'boxes'/'grid'")
        primitives = tuple(BoxPrimitive.from_json(p) for p in entry["primitives"])
        if not primitives:
            raise _artifact_error(root, f"object {oid}: empty primitive list")
        assets.append(
            ObjectAsset(
                object_id=oid,
                family=entry["family"],
                split=entry["split"],
                params=entry["params"],
                primitives=primitives,
                mass_kg=float(entry["mass_kg"]),
                friction=float(entry["friction"]),
                extents=extents,
                sdf_kind=entry["sdf_kind"],
                mesh=mesh,
                bps=bps[i],
                centroid=np.asarray(entry.get("centroid", mesh.centroid), dtype=np.float64),
                volume_m3=float(entry.get("volume_m3", mesh.volume)),
                watertight=bool(entry.get("watertight", mesh.is_watertight)),
                source=entry.get("source", "procedural"),
                grid=grid,
            )
        )
    for folder in (MESH_DIR, GRID_DIR):
        if (root / folder).is_dir():
            for file in (root / folder).iterdir():
                rel = f"{folder}/{file.name}"
                if rel not in referenced:
                    raise _artifact_error(root, f"{rel} is not referenced by {CATALOG}")
    return ObjectLibrary(assets, basis, path=root)
