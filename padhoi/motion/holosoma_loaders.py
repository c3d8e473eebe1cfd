"""Loaders of holosoma's installed ``demo_data`` (OMOMO demo tensors and joints-only climbing mocap) ->
smpl22 ``MotionRecord`` (Z-up, metres, wxyz, 30 fps).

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
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from padhoi.geometry import rotations as rot
from padhoi.motion.record import MotionRecord, MotionRecordError, check_plausible
from padhoi.motion.source_common import TARGET_FPS, holosoma_largebox_mesh

CLIMB_FPS = 30.0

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


__all__ = [
    "CLIMB_JOINTS",
    "DEMO_TO_SMPL24",
    "OMOMO_DEMO_JOINTS",
    "load_climb_file",
    "load_omomo_demo_file",
    "smpl24_local_from_global",
]
