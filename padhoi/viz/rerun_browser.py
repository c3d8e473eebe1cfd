"""Browse a built HOI dataset (the ``shards`` artifact) in Rerun (``padhoi viz dataset``), the way LeRobot's
``visualize_dataset`` browses its datasets: an ``.rrd`` file to open with ``rerun browse.rrd``, or the live viewer.

One recording (application id ``padhoi_dataset``) with one entity subtree per episode and a default blueprint with one
tab per episode (its 3D view, its text and its signals), so episodes never overlap in a view and every tab has the same
layout. (One recording per episode would be LeRobot's choice, but the SDK writes one recording per file sink, and
recordings concatenated into one ``.rrd`` are not readable back as one file.) World frame: Z-up, metres; timelines
``frame`` (sequence: the episode's frame index) and ``time`` (duration: frame / fps of the manifest)::

    episodes/<e>                       ViewCoordinates RIGHT_HAND_Z_UP (static)
    episodes/<e>/body/joints           Points3D, 24 per frame: SMPL-22 + the two hand joints (SMPL_JOINT_NAMES)
    episodes/<e>/body/bones            LineStrips3D, 23 per frame: joint -> parent (SMPL_PARENTS); left blue, right red
    episodes/<e>/body/root_path        LineStrips3D (static): the pelvis path over the episode
    episodes/<e>/hands                 Points3D, 2 per frame [l_hand, r_hand]: green in contact, grey otherwise
    episodes/<e>/object                Transform3D per frame: object frame -> world (obj_trans, obj_rot)
    episodes/<e>/object/mesh           Mesh3D (static, object frame): the objects library's mesh, when there is one
    episodes/<e>/object/surface        Points3D (static, object frame): else the BPS surface points (basis + delta)
    episodes/<e>/info                  TextDocument (markdown, static): prompt and manifest row
    episodes/<e>/signals/<name>        Scalars per frame: root_height_m, object_height_m, contact/<l_hand|r_hand|
                                       l_foot|r_foot> (0/1), hand_object_distance_m/<left|right>

``<e>`` is ``<store index:04d>_<episode_id>`` with characters other than ``[A-Za-z0-9_-]`` replaced by ``_`` (unique,
sorted in store order). Object meshes come from an objects artifact (``padhoi.objects.load_library``): the one given,
else the dataset's upstream ``objects`` artifact when the dataset sits in an artifact store beside it; without one the
object is drawn from the dataset's own ``objects.npz`` (BPS surface points), as ``padhoi dataset report`` does. The
hand-object distance is the library's signed distance (what contacts were labelled with), else the distance to the
nearest BPS surface point (unsigned, approximate).
"""

from __future__ import annotations

import json
import re
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from padhoi.body.constants import L_HAND, R_HAND, SMPL_PARENTS

if TYPE_CHECKING:
    from padhoi.dataset.store import HOIDataStore

APPLICATION_ID = "padhoi_dataset"
RERUN_REQUIREMENT = "rerun-sdk==0.47.0"
DEFAULT_MAX_EPISODES = 20
CONTACT_CHANNELS = ("l_hand", "r_hand", "l_foot", "r_foot")  # the store's contacts (N, 4) columns
_CONTACT_RGBA = np.array([40, 200, 60, 255], np.uint8)
_FREE_RGBA = np.array([150, 150, 150, 255], np.uint8)
_OBJECT_RGBA = np.array([230, 160, 60, 255], np.uint8)


def import_rerun() -> Any:
    """The ``rerun`` module; ImportError with the one-line install hint when it is missing."""
    try:
        import rerun
    except ImportError as exc:
        raise ImportError(
            f"Rerun is not installed: pip install '{RERUN_REQUIREMENT}' (or the padhoi 'viz' extra)"
        ) from exc
    return rerun


def episode_entity(index: int, episode_id: str) -> str:
    """Entity root of store episode ``index``: ``episodes/<index:04d>_<episode_id sanitised>``."""
    return f"episodes/{index:04d}_{re.sub(r'[^A-Za-z0-9_-]+', '_', episode_id).strip('_')}"


def select_episodes(
    n_episodes: int, episodes: Sequence[int] | None = None, max_episodes: int | None = DEFAULT_MAX_EPISODES
) -> list[int]:
    """Store indices to log: ``episodes`` (checked against ``[0, n_episodes)``, duplicates dropped, order kept), else
    the first ``max_episodes`` (all when None). ValueError naming the field and the valid range otherwise."""
    if n_episodes == 0:
        raise ValueError("episodes: the dataset has no episodes")
    if episodes is not None:
        if len(episodes) == 0:
            raise ValueError(f"episodes: empty; give indices in [0, {n_episodes})")
        for i in episodes:
            if not 0 <= int(i) < n_episodes:
                raise ValueError(
                    f"episodes: index {int(i)} is out of range [0, {n_episodes}) "
                    f"(the dataset has {n_episodes} episodes)"
                )
        return list(dict.fromkeys(int(i) for i in episodes))
    if max_episodes is not None and max_episodes < 1:
        raise ValueError(f"max_episodes: {max_episodes} must be >= 1")
    return list(range(n_episodes if max_episodes is None else min(n_episodes, max_episodes)))


def upstream_objects_folder(store_path: str | Path) -> Path | None:
    """The dataset's upstream ``objects`` artifact folder when the dataset is an artifact of a store (its
    ``manifest.json`` names the key) and that artifact sits beside it (``<root>/objects/<key>``); else None."""
    store_path = Path(store_path)
    manifest = store_path / "manifest.json"
    if not manifest.is_file():
        return None
    try:
        key = json.loads(manifest.read_text()).get("upstream", {}).get("objects")
    except (OSError, ValueError, AttributeError):
        return None
    folder = store_path.parent.parent / "objects" / str(key)
    return folder if key and (folder / "catalog.json").is_file() else None


def _bone_colors() -> np.ndarray:
    """``(23, 4)`` uint8 colour of the bone ending at joint 1..23 (left blue, right red, middle grey)."""
    from matplotlib.colors import to_rgba_array

    from padhoi.viz.skeleton import side_colors

    return (to_rgba_array(side_colors("smpl22"))[1:] * 255).round().astype(np.uint8)


def _markdown(row: dict[str, Any], index: int, geometry: str, distance: str) -> str:
    """The episode's TextDocument: its prompt, then its manifest row as a table."""
    fields = (
        "episode_id",
        "source",
        "task",
        "object_id",
        "object_family",
        "object_split",
        "split",
        "success",
        "length",
        "fps",
        "contact_ratio",
        "penetration_m",
        "upstream_stage",
        "upstream_key",
    )
    lines = [f"# {row.get('episode_id', index)}", "", f"> {row.get('text') or '(no text)'}", ""]
    lines += ["| field | value |", "|---|---|", f"| store index | {index} |"]
    lines += [f"| {k} | {row[k]} |" for k in fields if k in row]
    lines += [f"| object geometry | {geometry} |", f"| hand-object distance | {distance} |"]
    return "\n".join(lines) + "\n"


class _ObjectGeometry:
    """Object shapes for the browser: library meshes + SDF when an objects artifact is at hand, else the dataset's
    BPS surface points (object frame, m)."""

    def __init__(self, ds: HOIDataStore, objects: str | Path | None) -> None:
        self.ds = ds
        self.library = None
        self.source = "bps surface points (objects.npz)" if ds.bps_basis is not None else "none"
        if objects is not None:
            from padhoi.objects import load_library

            self.library = load_library(objects)
            self.source = f"objects library {Path(objects)}"
        self._surface: dict[str, Any] = {}

    def kind(self, object_id: str) -> str:
        """``mesh`` | ``bps_points`` | ``none``."""
        if self.library is not None and object_id in self.library:
            return "mesh"
        return "bps_points" if self.ds.bps_basis is not None and object_id in self.ds.object_index else "none"

    def surface_points(self, object_id: str) -> np.ndarray:
        """``(1024, 3)`` float32 BPS surface points of the object (object frame)."""
        return self.ds.surface_points(object_id)

    def hand_distance(self, object_id: str, local: np.ndarray) -> tuple[np.ndarray | None, str]:
        """Distance ``(T, 2)`` m of object-frame hand points ``local (T, 2, 3)`` to the object, and what it is."""
        kind = self.kind(object_id)
        if kind == "mesh":
            phi = np.asarray(self.library[object_id].sdf(local), np.float64)
            return phi, "signed distance (objects library)"
        if kind == "bps_points":
            from scipy.spatial import cKDTree

            if object_id not in self._surface:
                self._surface[object_id] = cKDTree(self.surface_points(object_id))
            d, _ = self._surface[object_id].query(local.reshape(-1, 3))
            return d.reshape(local.shape[:-1]), "nearest BPS surface point (unsigned, approximate)"
        return None, "n/a (no object geometry)"


def _log_episode(
    rr: Any, rec: Any, ds: HOIDataStore, index: int, geometry: _ObjectGeometry, bone_rgba: np.ndarray
) -> dict[str, Any]:
    """Log store episode ``index`` under its entity root; returns what was logged."""
    from padhoi.geometry.rotations import matrix_to_quat
    from padhoi.metrics.frames import world_to_object

    row = ds.episodes.slice(index, 1).to_pylist()[0]
    a = ds.reader.read_episode(index)
    joints = np.asarray(a["joints"], np.float32)  # (T, 24, 3) world, m
    t = len(joints)
    fps = float(row.get("fps") or 30.0)
    e = episode_entity(index, str(row.get("episode_id", index)))
    frame = np.arange(t, dtype=np.int64)
    times = [rr.TimeColumn("frame", sequence=frame), rr.TimeColumn("time", duration=frame / fps)]

    def per_frame(entity: str, columns: Any) -> None:
        rec.send_columns(f"{e}/{entity}", indexes=times, columns=columns)

    rec.log(e, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    # body
    n_j = joints.shape[1]
    per_frame("body/joints", rr.Points3D.columns(positions=joints.reshape(-1, 3)).partition(np.full(t, n_j)))
    rec.log(f"{e}/body/joints", rr.Points3D.from_fields(radii=0.02, colors=[60, 60, 60]), static=True)
    parents = np.asarray(SMPL_PARENTS[1:n_j])
    bones = np.stack([joints[:, 1:n_j], joints[:, parents]], axis=2)  # (T, J-1, 2, 3)
    per_frame(
        "body/bones", rr.LineStrips3D.columns(strips=bones.reshape(-1, 2, 3)).partition(np.full(t, n_j - 1))
    )
    rec.log(
        f"{e}/body/bones", rr.LineStrips3D.from_fields(radii=0.012, colors=bone_rgba[: n_j - 1]), static=True
    )
    rec.log(
        f"{e}/body/root_path",
        rr.LineStrips3D([np.asarray(a["root_trans"], np.float32)], radii=0.005, colors=[[120, 120, 200]]),
        static=True,
    )
    # hand contacts
    contacts = np.asarray(a["contacts"]) > 0  # (T, 4) [l_hand, r_hand, l_foot, r_foot]
    hands = joints[:, [L_HAND, R_HAND]]  # (T, 2, 3)
    colors = np.where(contacts[:, :2, None], _CONTACT_RGBA, _FREE_RGBA)  # (T, 2, 4)
    per_frame(
        "hands",
        rr.Points3D.columns(positions=hands.reshape(-1, 3), colors=colors.reshape(-1, 4)).partition(
            np.full(t, 2)
        ),
    )
    rec.log(f"{e}/hands", rr.Points3D.from_fields(radii=0.035), static=True)
    # object: per-frame pose, static shape in the object frame
    obj_trans = np.asarray(a["obj_trans"], np.float64)
    obj_rot = np.asarray(a["obj_rot"], np.float64)  # (T, 3, 3) object -> world
    quat_xyzw = matrix_to_quat(obj_rot)[:, [1, 2, 3, 0]]
    per_frame("object", rr.Transform3D.columns(translation=obj_trans, quaternion=quat_xyzw))
    oid = str(row["object_id"])
    kind = geometry.kind(oid)
    if kind == "mesh":
        mesh = geometry.library[oid].mesh
        rec.log(
            f"{e}/object/mesh",
            rr.Mesh3D(
                vertex_positions=np.asarray(mesh.vertices, np.float32),
                triangle_indices=np.asarray(mesh.faces, np.uint32),
                vertex_normals=np.asarray(mesh.vertex_normals, np.float32),
                albedo_factor=_OBJECT_RGBA,
            ),
            static=True,
        )
    elif kind == "bps_points":
        rec.log(
            f"{e}/object/surface",
            rr.Points3D(geometry.surface_points(oid), radii=0.006, colors=_OBJECT_RGBA),
            static=True,
        )
    # signals
    signals = {
        "root_height_m": np.asarray(a["root_trans"], np.float64)[:, 2],
        "object_height_m": obj_trans[:, 2],
        **{f"contact/{c}": contacts[:, k].astype(np.float64) for k, c in enumerate(CONTACT_CHANNELS)},
    }
    local = world_to_object(hands.astype(np.float64), obj_trans, obj_rot)  # (T, 2, 3) object frame
    dist, dist_kind = geometry.hand_distance(oid, local)
    if dist is not None:
        signals["hand_object_distance_m/left"] = dist[:, 0]
        signals["hand_object_distance_m/right"] = dist[:, 1]
    for name, values in signals.items():
        per_frame(f"signals/{name}", rr.Scalars.columns(scalars=values))
    rec.log(
        f"{e}/info",
        rr.TextDocument(_markdown(row, index, kind, dist_kind), media_type=rr.MediaType.MARKDOWN),
        static=True,
    )
    return {
        "index": index,
        "episode_id": str(row.get("episode_id", index)),
        "entity": e,
        "frames": t,
        "fps": fps,
        "object_id": oid,
        "object_geometry": kind,
        "signals": sorted(signals),
    }


def _blueprint(rrb: Any, entities: list[tuple[str, str]]) -> Any:
    """One tab per episode ``(entity, tab name)``: 3D view | (text above signals)."""
    tabs = [
        rrb.Horizontal(
            rrb.Spatial3DView(origin=f"/{e}", name=name),
            rrb.Vertical(
                rrb.TextDocumentView(origin=f"/{e}/info", name="episode"),
                rrb.TimeSeriesView(origin=f"/{e}/signals", name="signals"),
                row_shares=[1, 2],
            ),
            column_shares=[3, 2],
            name=name,
        )
        for e, name in entities
    ]
    return rrb.Blueprint(rrb.Tabs(*tabs), rrb.TimePanel(state="expanded"))


def log_dataset(
    store_path: str | Path,
    out_path: str | Path | None,
    episodes: Sequence[int] | None = None,
    *,
    max_episodes: int | None = DEFAULT_MAX_EPISODES,
    objects: str | Path | None = None,
    spawn: bool = False,
) -> dict[str, Any]:
    """Log episodes of the dataset folder ``store_path`` to Rerun: to the ``.rrd`` file ``out_path`` and/or, with
    ``spawn``, a live viewer. ``episodes``: store indices (default: the first ``max_episodes``; None = all);
    ``objects``: an objects artifact folder for the meshes (default: ``upstream_objects_folder``). Returns
    ``{"out", "application_id", "recording_id", "object_geometry", "frames", "episodes": [{"index", "episode_id",
    "entity", "frames", "fps", "object_id", "object_geometry", "signals"}]}``. ValueError (naming the field) for a
    bad selection or output."""
    if out_path is None and not spawn:
        raise ValueError("out: give an .rrd path to write, or spawn=True for the live viewer")
    out = None if out_path is None else Path(out_path)
    if out is not None and out.suffix != ".rrd":
        raise ValueError(f"out: {out} must end in .rrd")
    from padhoi.dataset.store import HOIDataStore  # heavy: zarr

    ds = HOIDataStore(store_path)
    picked = select_episodes(ds.n_episodes, episodes, max_episodes)
    rr = import_rerun()
    import rerun.blueprint as rrb

    if objects is not None:
        geometry = _ObjectGeometry(ds, objects)
    else:
        try:  # the upstream objects artifact, when it is beside the dataset and readable
            geometry = _ObjectGeometry(ds, upstream_objects_folder(ds.path))
        except (OSError, ValueError):
            geometry = _ObjectGeometry(ds, None)
    ids = ds.episodes.column("episode_id").to_pylist()
    entities = [(episode_entity(i, str(ids[i])), f"{i}: {ids[i]}") for i in picked]
    recording_id = str(uuid.uuid4())
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    sinks = []
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(out))
    if spawn:
        rr.spawn(connect=False, recording=rec)
        sinks.append(rr.GrpcSink())
    rec.set_sinks(*sinks, default_blueprint=_blueprint(rrb, entities))
    rec.send_recording_name(f"{ds.path.name}: {len(picked)} of {ds.n_episodes} episodes")
    bone_rgba = _bone_colors()
    logged = [_log_episode(rr, rec, ds, i, geometry, bone_rgba) for i in picked]
    rec.flush()
    rec.disconnect()  # closes the file sink: the .rrd gets its footer
    return {
        "out": None if out is None else str(out),
        "application_id": APPLICATION_ID,
        "recording_id": recording_id,
        "object_geometry": geometry.source,
        "frames": int(sum(r["frames"] for r in logged)),
        "episodes": logged,
    }
