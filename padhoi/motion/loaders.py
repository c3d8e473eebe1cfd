"""Motion-source loaders -> ``MotionRecord`` (Z-up, metres, wxyz, resampled to the source's fps, default 30).

Registry: ``LOADERS[kind]`` (kind in deepmimic | omomo | omomo_demo | climb_demo | amass); use
:func:`load_source` (one ``MotionSourceConfig``) or :func:`list_clips`. Every loader raises
``MotionRecordError`` naming the file and what is wrong for malformed input, and for implausible input
(``padhoi.motion.record.check_plausible``: non-finite values, |position| >= 1000 m, fps outside [1, 1000],
more than 1e6 frames or an hour). Files are read as data only: JSON, ``np.load`` without pickle,
``torch.load(weights_only=True)`` and, for OMOMO joblib, the restricted unpickler of ``padhoi.safe_load``.

**DeepMimic** (``pybullet_data/data/motions/humanoid3d_*.txt``): JSON ``{"Loop", "Frames"}``,
44 floats/frame: ``dt`` (s, to the next frame), root pos (3), root quat (wxyz), then in this order
chest, neck, right hip (4), right knee (1), right ankle (4), right shoulder (4), right elbow (1),
left hip (4), left knee (1), left ankle (4), left shoulder (4), left elbow (1). Y-up (+X forward,
+Z right). Mapped to ``HUMANOID_BODY_NAMES``: torso<-chest, head<-neck, right_upper_arm<-right
shoulder, right_lower_arm<-right elbow, right_hand<-identity (welded), left arm alike,
right_thigh<-right hip, right_shin<-right knee, right_foot<-right ankle, left leg alike. The
world and every body frame are rotated Y-up -> Z-up (``C = Rx(+90°)``; positions ``C p``,
quaternions ``C R Cᵀ``). 1-DoF knee/elbow angles θ are about DeepMimic's +Z, i.e. padhoi's -Y:
``local = axis_angle((0, -θ, 0))``. Varying dt is resampled to 30 fps.

**OMOMO demo** (holosoma ``demo_data/OMOMO_new/*.pt``, InterMimic layout, [T, 591], 30 fps, Z-up):
``0:3`` root (pelvis) pos, ``3:7`` root quat xyzw, ``9:162`` 51 local axis-angles (SMPL-H joints
1..51), ``162:318`` 52 joint positions, ``318:321`` box pos, ``321:325`` box quat xyzw,
``330`` object-contact flag, ``331:383`` 52 per-body contact labels (1 = contact),
``383:591`` 52 world body quats xyzw. The 52 bodies are in depth-first SMPL-H order
(``OMOMO_DEMO_JOINTS``); their rest frames are Z-up facing +X, left +Y, i.e. padhoi's canonical
frame, so local rotations = ``R_parentᵀ R_body`` of the world quats. SMPL-22(+2) picks
``DEMO_TO_SMPL24`` (hands 22/23 = L/R_Middle1). Hand contact = any contact on the wrist or its
fingers. Object ``omomo_largebox``; its pose is moved from the mesh origin to the mesh AABB centre.

**Climb demo** (``demo_data/climb/*/..._joint_positions_*.npy``, ``(T, 53, 3)``, Z-up metres,
``MOCAP_DEMO_JOINTS`` order, 30 fps assumed): joints-only smpl22 records (no rotations):
spine1<-Spine, spine3<-Spine1, spine2 = their midpoint (approximation), collars<-Left/RightShoulder,
shoulders<-Left/RightArm, hands 22/23<-Left/RightHandMiddle1.

**OMOMO joblib** (``*_diffusion_manip_seq_joints24.p``, docs/conventions.md#omomo-joblib-format):
SMPL-X native-frame axis-angles -> canonical via ``smpl_params_to_canonical``; pelvis = ``trans - trans2joint``; object pose
as given (OMOMO mesh frame, ``meta['obj_frame']='omomo_mesh'``; moved to the AABB centre when
``captured_objects/<obj>_cleaned_simplified.obj`` is found next to the file); ``obj_scale`` in meta.

**AMASS** ``.npz`` (``poses (T, 156|165)``, ``trans (T, 3)``, ``betas``, ``mocap_framerate``, Z-up
world): native SMPL-H axis-angles -> canonical; pelvis = ``trans + J_pelvis(betas)`` from the smplx
body model when it is one with matching betas, else the SMPL-H mean-shape pelvis
``SMPLH_MEAN_PELVIS`` (approximation, ``meta['pelvis_offset']='mean'``).
"""

from __future__ import annotations

import fnmatch
import importlib.util
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from padhoi.geometry import rotations as rot
from padhoi.motion.configuration_motion import MotionSourceConfig
from padhoi.motion.record import Y_UP_TO_Z_UP, MotionRecord, MotionRecordError, check_plausible

TARGET_FPS = 30.0
CLIMB_FPS = 30.0
SMPLH_MEAN_PELVIS = np.array(
    [-0.0018, -0.2233, 0.0282]
)  # native-frame rest pelvis of the mean SMPL-H body (m)

# --------------------------------------------------------------------------- installed data locations


def _package_dir(name: str) -> Path:
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.submodule_search_locations:
        raise MotionRecordError(
            f"package {name!r} is not installed; install it (see README) or set the source path"
        )
    return Path(list(spec.submodule_search_locations)[0])


def deepmimic_default_dir() -> Path:
    return _package_dir("pybullet_data") / "data" / "motions"


def holosoma_demo_dir() -> Path:
    return _package_dir("holosoma_retargeting") / "demo_data"


def holosoma_largebox_mesh() -> Path:
    return _package_dir("holosoma_retargeting") / "models" / "largebox" / "largebox.obj"


# --------------------------------------------------------------------------- DeepMimic
_C_QUAT = rot.matrix_to_quat(Y_UP_TO_Z_UP)
# (humanoid body index, number of floats) in file order after the root
DEEPMIMIC_LAYOUT: tuple[tuple[int, int], ...] = (
    (1, 4),
    (2, 4),  # chest -> torso, neck -> head
    (9, 4),
    (10, 1),
    (11, 4),
    (3, 4),
    (4, 1),  # right hip/knee/ankle -> thigh/shin/foot, right shoulder/elbow
    (12, 4),
    (13, 1),
    (14, 4),
    (6, 4),
    (7, 1),  # left
)


def _yup_quat_to_zup(q: np.ndarray) -> np.ndarray:
    c = np.broadcast_to(_C_QUAT, q.shape)
    return rot.quat_normalize(rot.quat_mul(rot.quat_mul(c, q), rot.quat_conjugate(c)))


def load_deepmimic_file(path: str | Path, fps: float = TARGET_FPS, name: str | None = None) -> MotionRecord:
    """One DeepMimic ``humanoid3d_*.txt`` clip -> humanoid15 record at ``fps`` (see module docstring)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
        frames = np.asarray(data["Frames"], dtype=np.float64)
    except (OSError, json.JSONDecodeError, KeyError, ValueError, TypeError) as exc:
        raise MotionRecordError(
            f"{p}: not a DeepMimic motion file (JSON with 'Frames': [[44 floats], ...]): {exc}"
        ) from exc
    if frames.ndim != 2 or frames.shape[1] != 44 or frames.shape[0] < 2:
        raise MotionRecordError(
            f"{p}: 'Frames' must be (T>=2, 44) (dt, root pos 3, root quat 4, 8 joint quats, 4 angles), got {frames.shape}"
        )
    dt = frames[:-1, 0]
    if np.any(dt <= 0):
        raise MotionRecordError(f"{p}: frame durations (column 0) must be > 0 except the last frame's")
    t = frames.shape[0]
    check_plausible(
        str(p),
        frames=t,
        positions={"Frames[:, 1:4] (root position)": frames[:, 1:4]},
        values={"Frames": frames},
        frame_dt=dt,
        dt_field="Frames[:, 0] (dt)",
    )
    root_pos = frames[:, 1:4] @ Y_UP_TO_Z_UP.T
    root_q = _yup_quat_to_zup(frames[:, 4:8])
    local = np.zeros((t, 14, 4))
    local[..., 0] = 1.0
    col = 8
    for body, n in DEEPMIMIC_LAYOUT:
        if n == 4:
            local[:, body - 1] = _yup_quat_to_zup(frames[:, col : col + 4])
        else:
            theta = frames[:, col]
            aa = np.stack([np.zeros(t), -theta, np.zeros(t)], -1)
            local[:, body - 1] = rot.axis_angle_to_quat(aa)
        col += n
    assert col == 44
    from padhoi.body.humanoid import humanoid_fk

    body_pos, _ = humanoid_fk(root_pos, root_q, local)
    clip = name or p.stem.replace("humanoid3d_", "")
    rec = MotionRecord(
        name=clip,
        fps=1.0 / float(np.median(dt)),
        skeleton="humanoid15",
        root_trans=root_pos,
        root_rot=root_q,
        local_rot=local,
        joints=body_pos,
        text=f"A person performs a {clip.replace('_', ' ')} motion.",
        source="real",
        meta={"format": "deepmimic", "file": p.name, "loop": data.get("Loop", "none")},
    )
    times = np.concatenate([[0.0], np.cumsum(dt)])
    new_t = np.arange(int(np.floor(times[-1] * fps + 1e-6)) + 1) / fps
    frac = np.interp(new_t, times, np.arange(t, dtype=np.float64))
    return rec.sample_at(frac, fps)


# --------------------------------------------------------------------------- OMOMO demo (InterMimic layout)
OMOMO_DEMO_JOINTS: tuple[str, ...] = (
    "Pelvis",
    "L_Hip",
    "L_Knee",
    "L_Ankle",
    "L_Toe",
    "R_Hip",
    "R_Knee",
    "R_Ankle",
    "R_Toe",
    "Torso",
    "Spine",
    "Chest",
    "Neck",
    "Head",
    "L_Thorax",
    "L_Shoulder",
    "L_Elbow",
    "L_Wrist",
    "L_Index1",
    "L_Index2",
    "L_Index3",
    "L_Middle1",
    "L_Middle2",
    "L_Middle3",
    "L_Pinky1",
    "L_Pinky2",
    "L_Pinky3",
    "L_Ring1",
    "L_Ring2",
    "L_Ring3",
    "L_Thumb1",
    "L_Thumb2",
    "L_Thumb3",
    "R_Thorax",
    "R_Shoulder",
    "R_Elbow",
    "R_Wrist",
    "R_Index1",
    "R_Index2",
    "R_Index3",
    "R_Middle1",
    "R_Middle2",
    "R_Middle3",
    "R_Pinky1",
    "R_Pinky2",
    "R_Pinky3",
    "R_Ring1",
    "R_Ring2",
    "R_Ring3",
    "R_Thumb1",
    "R_Thumb2",
    "R_Thumb3",
)
# SMPL-24 joint j <- OMOMO demo body DEMO_TO_SMPL24[j]
DEMO_TO_SMPL24: tuple[int, ...] = tuple(
    OMOMO_DEMO_JOINTS.index(n)
    for n in (
        "Pelvis",
        "L_Hip",
        "R_Hip",
        "Torso",
        "L_Knee",
        "R_Knee",
        "Spine",
        "L_Ankle",
        "R_Ankle",
        "Chest",
        "L_Toe",
        "R_Toe",
        "Neck",
        "L_Thorax",
        "R_Thorax",
        "Head",
        "L_Shoulder",
        "R_Shoulder",
        "L_Elbow",
        "R_Elbow",
        "L_Wrist",
        "R_Wrist",
        "L_Middle1",
        "R_Middle1",
    )
)
OMOMO_DEMO_HAND_BODIES = (
    tuple(range(17, 33)),
    tuple(range(36, 52)),
)  # wrist + 15 finger bodies, [left, right]
OMOMO_DEMO_WIDTH = 591


def _xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    return q[..., [3, 0, 1, 2]]


def smpl24_local_from_global(global_quat: np.ndarray) -> np.ndarray:
    """World quats of the 22 SMPL body joints ``(T, 22, 4)`` -> local ``(T, 21, 4)`` (joints 1..21)."""
    from padhoi.body.constants import SMPL_PARENTS

    par = list(SMPL_PARENTS[1:22])
    return rot.quat_normalize(rot.quat_mul(rot.quat_conjugate(global_quat[:, par]), global_quat[:, 1:22]))


def load_omomo_demo_file(path: str | Path, name: str | None = None) -> MotionRecord:
    """One holosoma OMOMO_new ``.pt`` clip -> smpl22 record with the large box (see module docstring)."""
    import torch

    from padhoi.safe_load import load_torch

    p = Path(path)
    try:
        arr = load_torch(p, map_location="cpu", what="InterMimic/OMOMO tensor file")
        arr = (
            arr.detach().cpu().numpy().astype(np.float64)
            if isinstance(arr, torch.Tensor)
            else np.asarray(arr, dtype=np.float64)
        )
    except Exception as exc:
        raise MotionRecordError(f"{p}: cannot read an InterMimic/OMOMO tensor [T, 591]: {exc}") from exc
    if arr.ndim != 2 or arr.shape[1] != OMOMO_DEMO_WIDTH or arr.shape[0] < 2:
        raise MotionRecordError(
            f"{p}: expected a [T>=2, 591] tensor (InterMimic layout), got {list(arr.shape)}"
        )
    check_plausible(
        str(p),
        fps=TARGET_FPS,
        frames=arr.shape[0],
        positions={
            "[:, 0:3] (root position)": arr[:, 0:3],
            "[:, 162:318] (joint positions)": arr[:, 162:318],
            "[:, 318:321] (box position)": arr[:, 318:321],
        },
        values={"tensor": arr},
    )
    body_q = _xyzw_to_wxyz(arr[:, 383:591].reshape(-1, 52, 4))
    if np.any(np.abs(np.linalg.norm(body_q, axis=-1) - 1) > 1e-2):
        raise MotionRecordError(f"{p}: columns 383:591 are not unit body quaternions (xyzw); wrong layout?")
    g = rot.quat_normalize(body_q[:, list(DEMO_TO_SMPL24[:22])])
    joints = arr[:, 162:318].reshape(-1, 52, 3)[:, list(DEMO_TO_SMPL24)]
    contacts_body = arr[:, 331:383] > 0.5
    contacts = np.stack([contacts_body[:, list(h)].any(-1) for h in OMOMO_DEMO_HAND_BODIES], -1)
    obj_q = rot.quat_normalize(_xyzw_to_wxyz(arr[:, 321:325]))
    obj_t = arr[:, 318:321]
    centre = _largebox_centre()
    obj_t = obj_t + rot.quat_rotate(obj_q, np.broadcast_to(centre, obj_t.shape))
    clip = name or p.stem
    return MotionRecord(
        name=clip,
        fps=TARGET_FPS,
        skeleton="smpl22",
        root_trans=arr[:, 0:3],
        root_rot=g[:, 0],
        local_rot=smpl24_local_from_global(g),
        joints=joints,
        obj_id="omomo_largebox",
        obj_trans=obj_t,
        obj_rot=obj_q,
        contacts=contacts,
        task="carry",
        text="A person approaches a box, picks it up, and places it in the designated location.",
        source="real",
        meta={"format": "omomo_demo", "file": p.name, "subject": clip.split("_")[0]},
    )


def _largebox_centre() -> np.ndarray:
    """AABB centre of holosoma's ``largebox.obj`` in its mesh frame (0 if the mesh is missing)."""
    try:
        import trimesh

        mesh = trimesh.load(holosoma_largebox_mesh(), force="mesh", process=False)
        return np.asarray(mesh.bounds, dtype=np.float64).mean(0)
    except Exception:
        return np.zeros(3)


# --------------------------------------------------------------------------- climb demo (joints only)
CLIMB_JOINTS: tuple[str, ...] = (
    "Hips",
    "Spine",
    "Spine1",
    "Neck",
    "Head",
    "LeftShoulder",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "LeftHandThumb1",
    "LeftHandThumb2",
    "LeftHandThumb3",
    "LeftHandIndex1",
    "LeftHandIndex2",
    "LeftHandIndex3",
    "LeftHandMiddle1",
    "LeftHandMiddle2",
    "LeftHandMiddle3",
    "LeftHandRing1",
    "LeftHandRing2",
    "LeftHandRing3",
    "LeftHandPinky1",
    "LeftHandPinky2",
    "LeftHandPinky3",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "RightHandThumb1",
    "RightHandThumb2",
    "RightHandThumb3",
    "RightHandIndex1",
    "RightHandIndex2",
    "RightHandIndex3",
    "RightHandMiddle1",
    "RightHandMiddle2",
    "RightHandMiddle3",
    "RightHandRing1",
    "RightHandRing2",
    "RightHandRing3",
    "RightHandPinky1",
    "RightHandPinky2",
    "RightHandPinky3",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "LeftToeBase",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "RightToeBase",
    "LeftFootMod",
    "RightFootMod",
)
_CLIMB_TO_SMPL24 = (
    "Hips",
    "LeftUpLeg",
    "RightUpLeg",
    "Spine",
    "LeftLeg",
    "RightLeg",
    None,
    "LeftFoot",
    "RightFoot",
    "Spine1",
    "LeftToeBase",
    "RightToeBase",
    "Neck",
    "LeftShoulder",
    "RightShoulder",
    "Head",
    "LeftArm",
    "RightArm",
    "LeftForeArm",
    "RightForeArm",
    "LeftHand",
    "RightHand",
    "LeftHandMiddle1",
    "RightHandMiddle1",
)


def load_climb_file(path: str | Path, name: str | None = None) -> MotionRecord:
    """One holosoma climb ``.npy`` ``(T, 53, 3)`` -> joints-only smpl22 record (see module docstring)."""
    p = Path(path)
    try:
        a = np.load(p, allow_pickle=False).astype(np.float64)
    except Exception as exc:
        raise MotionRecordError(f"{p}: cannot read joint positions .npy: {exc}") from exc
    if a.ndim != 3 or a.shape[1:] != (len(CLIMB_JOINTS), 3) or a.shape[0] < 2:
        raise MotionRecordError(
            f"{p}: expected (T>=2, {len(CLIMB_JOINTS)}, 3) joint positions, got {a.shape}"
        )
    check_plausible(str(p), fps=CLIMB_FPS, frames=a.shape[0], positions={"joint positions": a})
    idx = {n: i for i, n in enumerate(CLIMB_JOINTS)}
    joints = np.zeros((a.shape[0], 24, 3))
    for j, n in enumerate(_CLIMB_TO_SMPL24):
        if n is not None:
            joints[:, j] = a[:, idx[n]]
    joints[:, 6] = 0.5 * (a[:, idx["Spine"]] + a[:, idx["Spine1"]])
    clip = name or p.parent.name
    return MotionRecord(
        name=clip,
        fps=CLIMB_FPS,
        skeleton="smpl22",
        root_trans=joints[:, 0],
        joints=joints,
        task="climb",
        text="A person climbs onto a platform.",
        source="real",
        meta={"format": "climb_demo", "file": p.name, "joints_only": True},
    )


# --------------------------------------------------------------------------- OMOMO joblib
_OMOMO_KEYS = (
    "seq_name",
    "trans",
    "root_orient",
    "pose_body",
    "betas",
    "trans2joint",
    "obj_trans",
    "obj_rot",
)


def omomo_record_from_dict(seq: dict, where: str = "<omomo>", mesh_dir: Path | None = None) -> MotionRecord:
    """One OMOMO sequence dict (docs/conventions.md#omomo-joblib-format) -> smpl22 record (30 fps, Z-up)."""
    from padhoi.body.smplx_backend import smpl_params_to_canonical

    if not isinstance(seq, dict):
        raise MotionRecordError(f"{where}: an OMOMO sequence must be a dict, got {type(seq).__name__}")
    missing = [k for k in _OMOMO_KEYS if k not in seq]
    if missing:
        raise MotionRecordError(f"{where}: OMOMO sequence lacks keys {missing} (needs {list(_OMOMO_KEYS)})")
    name = str(seq["seq_name"])
    trans = np.asarray(seq["trans"], dtype=np.float64)
    t = trans.shape[0]
    shapes = {"trans": (t, 3), "root_orient": (t, 3), "pose_body": (t, 63), "obj_rot": (t, 3, 3)}
    for k, s in shapes.items():
        if np.asarray(seq[k]).shape != s:
            raise MotionRecordError(
                f"{where} [{name}]: {k} has shape {np.asarray(seq[k]).shape}, expected {s}"
            )
    check_plausible(
        f"{where} [{name}]",
        fps=TARGET_FPS,
        frames=t,
        positions={k: seq[k] for k in ("trans", "trans2joint", "obj_trans")},
        values={k: seq.get(k) for k in ("root_orient", "pose_body", "betas", "obj_rot", "obj_scale")},
    )
    obj_trans = np.asarray(seq["obj_trans"], dtype=np.float64).reshape(t, 3)
    root_rot, local_rot = smpl_params_to_canonical(
        np.asarray(seq["root_orient"], np.float64), np.asarray(seq["pose_body"], np.float64)
    )
    pelvis = trans - np.asarray(seq["trans2joint"], np.float64).reshape(1, 3)
    obj_rot = np.asarray(seq["obj_rot"], np.float64)
    obj_q = rot.matrix_to_quat(obj_rot)
    parts = name.split("_")
    obj_name = parts[1] if len(parts) >= 3 else "unknown"
    meta = {
        "format": "omomo",
        "subject": parts[0],
        "gender": str(seq.get("gender", "neutral")),
        "obj_frame": "omomo_mesh",
        "betas_model": "smplx",
    }
    if "obj_scale" in seq:
        scale = np.asarray(seq["obj_scale"], np.float64).reshape(-1)
        meta["obj_scale"] = float(np.median(scale))
    mesh = mesh_dir / f"{obj_name}_cleaned_simplified.obj" if mesh_dir is not None else None
    if mesh is not None and mesh.exists():
        import trimesh

        centre = np.asarray(trimesh.load(mesh, force="mesh", process=False).bounds).mean(0) * meta.get(
            "obj_scale", 1.0
        )
        obj_trans = obj_trans + (obj_rot @ centre[:, None])[..., 0]
        meta["obj_frame"] = "aabb_centre"
    return MotionRecord(
        name=name,
        fps=TARGET_FPS,
        skeleton="smpl22",
        root_trans=pelvis,
        root_rot=rot.matrix_to_quat(root_rot),
        local_rot=rot.matrix_to_quat(local_rot),
        betas=np.asarray(seq["betas"], np.float64).reshape(-1),
        obj_id=f"omomo_{obj_name}",
        obj_trans=obj_trans,
        obj_rot=obj_q,
        task="carry",
        text=f"A person interacts with a {obj_name}.",
        source="real",
        meta=meta,
    )


def load_omomo_joblib(path: str | Path) -> list[MotionRecord]:
    """A ``*_diffusion_manip_seq_joints24.p`` joblib file -> records (sorted by sequence name). Read through
    the restricted unpickler (``padhoi.safe_load``): arrays, dicts, lists and scalars only, no code."""
    from padhoi.safe_load import UnsafeDataError, load_joblib

    p = Path(path)
    try:
        data = load_joblib(p, what="OMOMO joblib file")
    except UnsafeDataError as exc:
        raise MotionRecordError(str(exc)) from None
    except Exception as exc:
        raise MotionRecordError(f"{p}: cannot read as an OMOMO joblib file: {exc}") from exc
    if not isinstance(data, dict):
        raise MotionRecordError(f"{p}: expected a dict of sequences, got {type(data).__name__}")
    mesh_dir = p.parent / "captured_objects"
    recs = [omomo_record_from_dict(v, where=f"{p}[{k}]", mesh_dir=mesh_dir) for k, v in data.items()]
    return sorted(recs, key=lambda r: r.name)


# --------------------------------------------------------------------------- AMASS
_AMASS_KEYS = ("poses", "trans", "betas", "mocap_framerate", "mocap_frame_rate", "gender")


def load_amass_npz(path: str | Path, body=None, name: str | None = None) -> MotionRecord:
    """One AMASS-style ``.npz`` -> smpl22 record at its own fps (resample afterwards). Only the entries used are
    read, without pickle (an object-array entry among them is refused: unpickling it could run code)."""
    from padhoi.body.smplx_backend import NATIVE_FROM_CANONICAL, smpl_params_to_canonical

    p = Path(path)
    d: dict[str, np.ndarray] = {}
    try:
        with np.load(p, allow_pickle=False) as z:
            for k in _AMASS_KEYS:
                if k in z.files:
                    try:
                        d[k] = z[k]
                    except ValueError as exc:
                        if "allow_pickle" not in str(exc):
                            raise
                        raise MotionRecordError(
                            f"{p}: npz entry {k!r} is a pickled object array; refusing to unpickle it "
                            "(only numeric/string arrays are data)"
                        ) from None
    except MotionRecordError:
        raise
    except Exception as exc:
        raise MotionRecordError(f"{p}: cannot read .npz: {exc}") from exc
    for k in ("poses", "trans"):
        if k not in d:
            raise MotionRecordError(
                f"{p}: AMASS npz lacks {k!r} (needs poses (T, 156|165), trans (T, 3), mocap_framerate)"
            )
    fps_key = (
        "mocap_framerate"
        if "mocap_framerate" in d
        else "mocap_frame_rate"
        if "mocap_frame_rate" in d
        else None
    )
    if fps_key is None:
        raise MotionRecordError(f"{p}: AMASS npz lacks 'mocap_framerate'")
    poses = np.asarray(d["poses"], np.float64)
    trans = np.asarray(d["trans"], np.float64)
    if poses.ndim != 2 or poses.shape[1] < 66 or trans.shape != (poses.shape[0], 3):
        raise MotionRecordError(
            f"{p}: poses must be (T, >=66) and trans (T, 3), got {poses.shape} and {trans.shape}"
        )
    betas = np.asarray(d["betas"], np.float64).reshape(-1) if "betas" in d else None
    fps = np.asarray(d[fps_key])
    if fps.size != 1 or not np.issubdtype(fps.dtype, np.number):
        raise MotionRecordError(
            f"{p}: {fps_key!r} must be one number (frames/s), got {fps.dtype} {fps.shape}"
        )
    check_plausible(
        str(p),
        fps=float(fps.reshape(())),
        fps_field=fps_key,
        frames=poses.shape[0],
        positions={"trans": trans},
        values={"poses": poses, "betas": betas},
    )
    root_rot, local_rot = smpl_params_to_canonical(poses[:, :3], poses[:, 3:66])
    meta = {
        "format": "amass",
        "file": p.name,
        "gender": str(d.get("gender", "neutral")),
        "betas_model": "smplh",
    }
    pelvis_native = SMPLH_MEAN_PELVIS
    meta["pelvis_offset"] = "mean"
    if body is not None and getattr(body, "backend_name", "") == "smplx" and betas is not None:
        import torch

        b = betas[: body.num_betas]
        if b.shape[0] == body.num_betas:
            j0 = body.rest_joints(torch.as_tensor(b, dtype=body.dtype))[0].double().numpy()
            pelvis_native = NATIVE_FROM_CANONICAL @ j0
            meta["pelvis_offset"] = "body_model"
    return MotionRecord(
        name=name or p.stem,
        fps=float(fps.reshape(())),
        skeleton="smpl22",
        root_trans=trans + pelvis_native,
        root_rot=rot.matrix_to_quat(root_rot),
        local_rot=rot.matrix_to_quat(local_rot),
        betas=betas,
        text="",
        source="real",
        meta=meta,
    )


# --------------------------------------------------------------------------- registry
def _select(names: list[str], src: MotionSourceConfig) -> list[str]:
    if src.clips is not None:
        unknown = [c for c in src.clips if c not in names]
        if unknown:
            raise MotionRecordError(
                f"motions.sources[{src.name}].clips: unknown clips {unknown}; available: {names[:40]}"
            )
        return list(src.clips)
    if src.glob is not None:
        sel = [n for n in names if fnmatch.fnmatch(n, src.glob)]
        if not sel:
            raise MotionRecordError(
                f"motions.sources[{src.name}].glob={src.glob!r} matches no clip; available: {names[:40]}"
            )
        return sel
    return names


def _clip_files(src: MotionSourceConfig) -> dict[str, Path]:
    if src.kind == "deepmimic":
        d = Path(src.path) if src.path else deepmimic_default_dir()
        files = sorted(d.glob("humanoid3d_*.txt")) if d.is_dir() else [d]
        return {f.stem.replace("humanoid3d_", ""): f for f in files}
    if src.kind == "omomo_demo":
        d = Path(src.path) if src.path else holosoma_demo_dir() / "OMOMO_new"
        files = sorted(d.glob("*.pt")) if d.is_dir() else [d]
        return {f.stem: f for f in files}
    if src.kind == "climb_demo":
        d = Path(src.path) if src.path else holosoma_demo_dir() / "climb"
        files = sorted(d.glob("*/*_joint_positions_*.npy")) if d.is_dir() else [d]
        return {f.parent.name if d.is_dir() else f.stem: f for f in files}
    if src.kind == "amass":
        d = Path(src.path)  # type: ignore[arg-type]
        files = sorted(d.rglob("*.npz")) if d.is_dir() else [d]
        return {str(f.relative_to(d).with_suffix("")) if d.is_dir() else f.stem: f for f in files}
    raise MotionRecordError(f"no clip files for kind {src.kind!r}")


def source_files(src: MotionSourceConfig) -> list[Path]:
    """Every file a source reads (for the artifact key's input fingerprints)."""
    if src.kind == "omomo":
        return [Path(src.path)] if src.path else []  # type: ignore[arg-type]
    return [f for f in _clip_files(src).values() if f.exists()]


def list_clips(src: MotionSourceConfig) -> list[str]:
    """Clip names the source offers (before clips/glob selection)."""
    if src.kind == "omomo":
        return [r.name for r in load_omomo_joblib(src.path)]  # type: ignore[arg-type]
    files = _clip_files(src)
    if not files or not all(f.exists() for f in files.values()):
        raise MotionRecordError(
            f"motions.sources[{src.name}]: no {src.kind} clip files at {src.path or 'the installed default'}"
        )
    return sorted(files)


def _finish(rec: MotionRecord, src: MotionSourceConfig) -> MotionRecord:
    if abs(rec.fps - src.fps) > 1e-6:
        rec = rec.resample(src.fps)
    if src.max_frames is not None and rec.num_frames > src.max_frames:
        rec = rec.trim(0, src.max_frames)
    meta = dict(rec.meta)
    meta["source_name"] = src.name
    meta["clip"] = rec.name
    changes = {"name": f"{src.name}/{rec.name}", "meta": meta}
    if src.text is not None:
        changes["text"] = src.text
    if src.task:
        changes["task"] = src.task
    return rec.replace(**changes)


def _load_files(src, body, fn: Callable[..., MotionRecord]) -> list[MotionRecord]:
    files = _clip_files(src)
    names = _select(sorted(files), src)
    return [fn(files[n], n, body) for n in names]


def _load_omomo_source(src: MotionSourceConfig) -> list[MotionRecord]:
    recs = load_omomo_joblib(src.path)  # type: ignore[arg-type]
    keep = set(_select([r.name for r in recs], src))
    return [r for r in recs if r.name in keep]


LOADERS: dict[str, Callable[[MotionSourceConfig, object], list[MotionRecord]]] = {
    "deepmimic": lambda s, b: _load_files(s, b, lambda f, n, _: load_deepmimic_file(f, fps=s.fps, name=n)),
    "omomo_demo": lambda s, b: _load_files(s, b, lambda f, n, _: load_omomo_demo_file(f, name=n)),
    "climb_demo": lambda s, b: _load_files(s, b, lambda f, n, _: load_climb_file(f, name=n)),
    "amass": lambda s, b: _load_files(s, b, lambda f, n, body: load_amass_npz(f, body=body, name=n)),
    "omomo": lambda s, b: _load_omomo_source(s),
}


def load_source(src: MotionSourceConfig, body=None) -> list[MotionRecord]:
    """Load, resample (to ``src.fps``), truncate and name (``'<source>/<clip>'``) every selected clip."""
    if src.kind not in LOADERS:
        raise MotionRecordError(
            f"motions.sources[{src.name}].kind={src.kind!r}: unknown; use one of {sorted(LOADERS)}"
        )
    return [_finish(r, src) for r in LOADERS[src.kind](src, body)]


__all__ = [
    "LOADERS",
    "load_source",
    "list_clips",
    "load_deepmimic_file",
    "load_omomo_demo_file",
    "load_climb_file",
    "load_omomo_joblib",
    "omomo_record_from_dict",
    "load_amass_npz",
    "deepmimic_default_dir",
    "holosoma_demo_dir",
    "holosoma_largebox_mesh",
    "OMOMO_DEMO_JOINTS",
    "DEMO_TO_SMPL24",
    "CLIMB_JOINTS",
    "DEEPMIMIC_LAYOUT",
]
