"""Where a body-mesh render's data comes from (``padhoi viz record``): any motion record as one
:class:`padhoi.motion.record.MotionRecord` plus its object tracks, and the objects' meshes.

**Sources** (:func:`load_render_source`): a record artifact (``motions``, ``retarget``, ``refine``: a folder with
``records/NNNNN_<name>.npz``, or that ``records`` folder), one record file, a ``shards`` dataset folder (episode
``index`` of its ``store.zarr``), or a ``padhoi generate`` output folder (``sequence.npz``, or ``sample_<i>/``
subfolders), each as a folder or a store reference (``refine:latest``, a key prefix; ``padhoi artifacts ls``).
**Object meshes** (:func:`attach_object_meshes`), first found: ``--objects``, the source's upstream objects artifact,
``objects:latest``, the installed OMOMO large box, a hull of the dataset's surface points, a placeholder cube.
Frames: Z-up world, metres; quaternions wxyz; contacts ``[left, right]`` hand. The renderer is
:mod:`padhoi.viz.mesh_render`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from padhoi.geometry import rotations as rot
from padhoi.motion.record import MotionRecord

PLACEHOLDER_EDGE = 0.4  # m, the cube drawn for an object whose mesh is nowhere to be found


@dataclass
class ObjectTrack:
    """One object of a clip: its per-frame pose and, once found, its mesh (object frame)."""

    object_id: str
    trans: np.ndarray  # (T, 3) world position of the object-frame origin, m
    rot: np.ndarray  # (T, 4) wxyz, object frame -> world
    vertices: np.ndarray | None = None  # (V, 3) object frame, m
    faces: np.ndarray | None = None  # (F, 3) int
    geometry: str = "none"  # where the mesh came from


@dataclass
class RenderSource:
    """A clip to render: the record, its objects, and what was read (``kind``: records | record file | shards |
    generate)."""

    record: MotionRecord
    objects: list[ObjectTrack]
    kind: str
    where: str
    folder: Path | None = None  # the artifact / output folder it came from (for finding its objects)
    surface_points: dict[str, np.ndarray] = field(
        default_factory=dict
    )  # object id -> (P, 3) BPS surface points


def resolve_source_path(source: str | Path, store_root: str | None = None) -> Path:
    """The local path ``source`` names: an existing file or folder as is, else a store reference
    (``refine:latest``, ``shards:6a4cb2bd``, a bare unique key prefix) resolved in ``store_root`` (default
    ``padhoi.artifacts.default_store_root``)."""
    from padhoi.artifacts import default_store_root
    from storage import ArtifactStore

    path = Path(source).expanduser()
    if path.exists():
        return path
    raw = str(source)
    if raw.startswith(("/", ".", "~")) or raw.count("/") > 1 or raw.endswith(".npz"):
        raise FileNotFoundError(
            f"{raw} does not exist; give a record artifact folder, a shards folder, a `padhoi generate` output "
            "folder, or a store reference such as refine:latest (padhoi artifacts ls)"
        )
    store = ArtifactStore(store_root or default_store_root())
    return Path(store.open_local(store.resolve(raw)))


def _pick(n: int, index: int, what: str) -> int:
    if n == 0:
        raise ValueError(f"{what}: holds nothing to render")
    if not -n <= index < n:
        raise IndexError(f"--index {index} is out of range: {what} holds {n} (give 0..{n - 1})")
    return index % n


def _track_from_record(rec: MotionRecord) -> list[ObjectTrack]:
    if not rec.has_object:
        return []
    return [ObjectTrack(rec.obj_id or "object", np.asarray(rec.obj_trans), np.asarray(rec.obj_rot))]


def _read_record_file(path: Path) -> MotionRecord:
    from padhoi.motion.record import check_record_plausible, record_from_arrays

    with np.load(path, allow_pickle=False) as z:
        return check_record_plausible(
            record_from_arrays({k: z[k] for k in z.files}, where=str(path)), str(path)
        )


def _records_source(folder: Path, index: int) -> RenderSource:
    """Record ``index`` (file order, as ``read_records``) of a record artifact or its ``records`` folder."""
    d = folder / "records" if (folder / "records").is_dir() else folder
    files = sorted(d.glob("[0-9]*.npz"))
    if not files:
        raise ValueError(
            f"{folder}: not a record artifact (no records/NNNNN_<name>.npz), shards folder (store.zarr) or "
            "generate output (sequence.npz)"
        )
    i = _pick(len(files), index, f"{d} ({len(files)} records)")
    rec = _read_record_file(files[i])
    artifact = d.parent if d.name == "records" else d
    return RenderSource(rec, _track_from_record(rec), "records", f"{d} record {i} of {len(files)}", artifact)


def _shards_source(folder: Path, index: int) -> RenderSource:
    """Episode ``index`` (store order) of a shards dataset: global 6D rotations -> local rotations."""
    from padhoi.body.kinematic import local_from_global
    from padhoi.dataset.store import HOIDataStore

    ds = HOIDataStore(folder)
    i = _pick(ds.n_episodes, index, f"{folder} ({ds.n_episodes} episodes)")
    row = ds.episodes.slice(i, 1).to_pylist()[0]
    a = ds.reader.read_episode(i)
    glob = rot.rot6d_to_matrix(np.asarray(a["rot6d"], np.float64))  # (T, 22, 3, 3)
    oid = str(row.get("object_id") or "object")
    rec = MotionRecord(
        name=str(row.get("episode_id") or f"episode_{i}"),
        fps=float(row.get("fps") or 30.0),
        skeleton="smpl22",
        root_trans=np.asarray(a["root_trans"], np.float64),
        root_rot=rot.matrix_to_quat(glob[:, 0]),
        local_rot=rot.matrix_to_quat(local_from_global(glob)),
        joints=np.asarray(a["joints"], np.float64),
        obj_id=oid,
        obj_trans=np.asarray(a["obj_trans"], np.float64),
        obj_rot=rot.matrix_to_quat(np.asarray(a["obj_rot"], np.float64)),
        contacts=np.asarray(a["contacts"])[:, :2] > 0,
        text=str(row.get("text") or ""),
        task=str(row.get("task") or ""),
        source=str(row.get("source") or "real") if row.get("source") in ("real", "sim") else "real",
    )
    surface = {}
    if ds.bps_basis is not None and oid in ds.object_index:
        surface[oid] = np.asarray(ds.surface_points(oid), np.float64)
    return RenderSource(
        rec, _track_from_record(rec), "shards", f"{folder} episode {i} of {ds.n_episodes}", folder, surface
    )


def _generate_source(path: Path, index: int) -> RenderSource:
    """A ``padhoi generate`` ``sequence.npz`` (file, its folder, or the ``sample_<i>`` folder ``index``)."""
    if path.is_dir():
        if (path / "sequence.npz").is_file():
            path = path / "sequence.npz"
        else:
            samples = sorted(path.glob("sample_*/sequence.npz"))
            path = samples[_pick(len(samples), index, f"{path} ({len(samples)} samples)")]
    with np.load(path, allow_pickle=False) as z:
        a = {k: z[k] for k in z.files}
    n = len(a["root_trans"])
    ids = [str(s) for s in np.atleast_1d(a["object_ids"])] if "object_ids" in a else []
    if not ids and "object" in a:
        ids = [str(a["object"])]
    contacts = a.get("contacts")
    rec = MotionRecord(
        name=path.parent.name or "generated",
        fps=float(a.get("fps", 30.0)),
        skeleton="smpl22",
        root_trans=a["root_trans"],
        root_rot=a["root_rot"],
        local_rot=a["local_rot"],
        joints=a.get("joints"),
        obj_id=ids[0] if ids else None,
        obj_trans=a.get("obj_trans"),
        obj_rot=a.get("obj_rot"),
        contacts=None if contacts is None else np.asarray(contacts)[:, :2] > 0.5,
        text=" | ".join(str(t) for t in np.atleast_1d(a["texts"])) if "texts" in a else "",
        source="sim",
    )
    tracks: list[ObjectTrack] = []
    if (
        len(ids) > 1 and "objects_trans" in a and "objects_rot" in a
    ):  # multi-object plans: (M, N, .) per object
        ot, orr = np.asarray(a["objects_trans"], np.float64), np.asarray(a["objects_rot"], np.float64)
        if ot.shape[0] != len(ids) and ot.shape[1] == len(ids):
            ot, orr = np.swapaxes(ot, 0, 1), np.swapaxes(orr, 0, 1)
        if orr.shape[-2:] == (3, 3):
            orr = rot.matrix_to_quat(orr)
        if ot.shape[:2] == (len(ids), n):
            tracks = [ObjectTrack(oid, ot[k], rot.quat_normalize(orr[k])) for k, oid in enumerate(ids)]
    if not tracks:
        tracks = _track_from_record(rec)
    return RenderSource(rec, tracks, "generate", str(path), path.parent)


def load_render_source(source: str | Path, index: int = 0, store_root: str | None = None) -> RenderSource:
    """The clip ``source`` names (see the module docstring), episode/record/sample ``index`` of it.
    FileNotFoundError / ValueError / IndexError with one line saying what to give."""
    path = resolve_source_path(source, store_root)
    if path.is_file():
        if path.suffix != ".npz":
            raise ValueError(f"{path}: not a record (.npz); give a record file, artifact or output folder")
        with np.load(path, allow_pickle=False) as z:
            keys = set(z.files)
        if "header" in keys:
            rec = _read_record_file(path)
            return RenderSource(rec, _track_from_record(rec), "record file", str(path), path.parent.parent)
        if {"root_trans", "root_rot", "local_rot"} <= keys:
            return _generate_source(path, index)
        raise ValueError(f"{path}: neither a motion record nor a generate sequence.npz")
    if (path / "store.zarr").is_dir():
        return _shards_source(path, index)
    if (path / "sequence.npz").is_file() or any(path.glob("sample_*/sequence.npz")):
        return _generate_source(path, index)
    return _records_source(path, index)


# ============================================================================ object meshes
def _upstream_objects(folder: Path | None) -> Path | None:
    """The ``objects`` artifact named in ``folder/manifest.json``'s upstream, when it sits beside it in the store."""
    if folder is None or not (folder / "manifest.json").is_file():
        return None
    try:
        key = json.loads((folder / "manifest.json").read_text()).get("upstream", {}).get("objects")
    except (OSError, ValueError, AttributeError):
        return None
    cand = folder.parent.parent / "objects" / str(key)
    return cand if key and (cand / "catalog.json").is_file() else None


def _latest_objects(store_root: str | None) -> Path | None:
    from padhoi.artifacts import artifact_folder

    try:
        return artifact_folder("objects:latest", "objects", store_root)
    except Exception:  # no store, no objects artifact: the caller falls back
        return None


def _catalog_mesh(folder: Path, object_id: str) -> tuple[np.ndarray, np.ndarray] | None:
    import trimesh

    try:
        entries = json.loads((folder / "catalog.json").read_text())
    except (OSError, ValueError):
        return None
    for e in entries if isinstance(entries, list) else []:
        if (
            isinstance(e, dict)
            and e.get("object_id") == object_id
            and (folder / str(e.get("mesh"))).is_file()
        ):
            m = trimesh.load(folder / str(e["mesh"]), force="mesh", process=False)
            return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)
    return None


def _placeholder_box(edge: float = PLACEHOLDER_EDGE) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    m = trimesh.creation.box(extents=(edge, edge, edge))
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


def attach_object_meshes(
    src: RenderSource, objects: str | Path | None = None, store_root: str | None = None
) -> RenderSource:
    """Give every object track of ``src`` a mesh (object frame, m), first found of: the objects artifact
    ``objects`` (folder or reference), the source's upstream objects artifact, ``objects:latest`` of the store, the
    OMOMO large box of the installed holosoma_retargeting, the convex hull of the dataset's BPS surface points, a
    0.4 m placeholder cube. ``track.geometry`` says which. Returns ``src`` (changed in place)."""
    folders: list[Path] = []
    if objects:
        from padhoi.artifacts import artifact_folder

        folders.append(artifact_folder(objects, "objects", store_root))
    for f in (_upstream_objects(src.folder), None if objects else _latest_objects(store_root)):
        if f is not None and f not in folders:
            folders.append(f)
    for tr in src.objects:
        for f in folders:
            got = _catalog_mesh(f, tr.object_id)
            if got is not None:
                tr.vertices, tr.faces, tr.geometry = *got, f"objects artifact {f}"
                break
        if tr.vertices is None and tr.object_id == "omomo_largebox":
            try:
                import trimesh

                from padhoi.objects.library import omomo_largebox_path

                m = trimesh.load(omomo_largebox_path(), force="mesh", process=False)
                tr.vertices, tr.faces = np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)
                tr.geometry = "holosoma_retargeting largebox.obj"
            except (FileNotFoundError, ImportError, ValueError):
                pass
        if tr.vertices is None and tr.object_id in src.surface_points:
            import trimesh

            hull = trimesh.convex.convex_hull(src.surface_points[tr.object_id])
            tr.vertices, tr.faces = np.asarray(hull.vertices, np.float64), np.asarray(hull.faces, np.int64)
            tr.geometry = "convex hull of the dataset's BPS surface points"
        if tr.vertices is None:
            tr.vertices, tr.faces = _placeholder_box()
            tr.geometry = f"placeholder {PLACEHOLDER_EDGE:.1f} m cube (no mesh found for {tr.object_id!r})"
    return src


__all__ = ["ObjectTrack", "RenderSource", "attach_object_meshes", "load_render_source", "resolve_source_path"]
