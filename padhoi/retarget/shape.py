"""Shape alignment (docs/paper.md#shape-alignment): fit body shape β so the kinematic body has the physics humanoid's
bone lengths (upper/lower arms, thighs, shins; left and right) and pelvis height.

Bones are measured between the SMPL joints that ``HUMANOID_TO_SMPL`` pairs with each humanoid body
and its parent (e.g. right_lower_arm ↔ r_elbow, right_upper_arm ↔ r_shoulder); the humanoid's
length is the norm of its rest offset. Pelvis height = pelvis joint z minus the lowest skinned
vertex z in the rest pose, target ``HUMANOID_STANDING_PELVIS_HEIGHT`` (0.89 m).
Loss = Σ_bones (ℓ_smpl − ℓ_humanoid)² + w_h (h_smpl − 0.89)² + λ‖β‖², Adam over β.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from padhoi.body.constants import (
    HUMANOID_BODY_NAMES,
    HUMANOID_OFFSETS,
    HUMANOID_PARENTS,
    HUMANOID_STANDING_PELVIS_HEIGHT,
    HUMANOID_TO_SMPL,
)
from padhoi.retarget.body_utils import BodyModelLike, identity_pose
from padhoi.retarget.configuration_retarget import BodyShapeConfig

# humanoid bodies whose offset to the parent is a limb bone (arms and legs)
LIMB_BODIES: tuple[str, ...] = (
    "right_lower_arm",
    "right_hand",
    "left_lower_arm",
    "left_hand",
    "right_shin",
    "right_foot",
    "left_shin",
    "left_foot",
)


@dataclass
class ShapeFit:
    """Fitted β and the residuals (metres; positive = kinematic body longer than the humanoid)."""

    betas: np.ndarray  # (num_betas,)
    bone_residuals: dict[str, float]
    pelvis_height: float  # m, fitted body
    pelvis_height_residual: float  # m
    pelvis_offset: np.ndarray  # (3,) SMPL pelvis joint minus humanoid pelvis body, pelvis frame (m)
    loss_initial: float
    loss_final: float

    def figures(self) -> dict[str, float]:
        res = np.array(list(self.bone_residuals.values()))
        return {
            "bone_residual_max_abs_m": float(np.abs(res).max()),
            "bone_residual_mean_abs_m": float(np.abs(res).mean()),
            "pelvis_height_m": self.pelvis_height,
            "pelvis_height_residual_m": self.pelvis_height_residual,
            "loss_initial": self.loss_initial,
            "loss_final": self.loss_final,
        }


def humanoid_bone_targets() -> dict[str, tuple[int, int, float]]:
    """``body name -> (smpl child joint, smpl parent joint, humanoid length m)`` for the limb bones."""
    out = {}
    for name in LIMB_BODIES:
        b = HUMANOID_BODY_NAMES.index(name)
        p = HUMANOID_PARENTS[b]
        out[name] = (HUMANOID_TO_SMPL[b], HUMANOID_TO_SMPL[p], float(np.linalg.norm(HUMANOID_OFFSETS[b])))
    return out


def shape_measurements(body: BodyModelLike, betas: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Differentiable limb lengths ``(8,)`` (order of :data:`LIMB_BODIES`) and pelvis height ``()`` in metres."""
    root_rot, local_rot = identity_pose(1, betas.dtype)
    zero = torch.zeros(1, 3, dtype=betas.dtype)
    joints = body.forward(zero, root_rot, local_rot, betas).joints[0]
    verts = body.skin(zero, root_rot, local_rot, betas)[0]
    targets = humanoid_bone_targets()
    child = torch.tensor([targets[n][0] for n in LIMB_BODIES])
    parent = torch.tensor([targets[n][1] for n in LIMB_BODIES])
    lengths = torch.linalg.norm(joints[child] - joints[parent], dim=-1)
    height = joints[0, 2] - verts[:, 2].min()
    return lengths, height


def fit_body_shape(
    body: BodyModelLike, config: BodyShapeConfig, beta_bound: float = 3.0, progress=None
) -> ShapeFit:
    """Optimise β (Adam, |β| ≤ ``beta_bound``) to match the humanoid's limb lengths and pelvis height."""
    targets = humanoid_bone_targets()
    target_len = torch.tensor([targets[n][2] for n in LIMB_BODIES], dtype=torch.float32)
    betas = torch.zeros(body.num_betas, dtype=torch.float32, requires_grad=True)
    opt = torch.optim.Adam([betas], lr=config.lr)

    def loss_fn() -> torch.Tensor:
        lengths, height = shape_measurements(body, betas)
        return (
            ((lengths - target_len) ** 2).sum()
            + config.pelvis_height_weight * (height - HUMANOID_STANDING_PELVIS_HEIGHT) ** 2
            + config.beta_reg * (betas**2).sum()
        )

    with torch.no_grad():
        loss0 = float(loss_fn())
    for it in range(config.iterations):
        opt.zero_grad()
        loss = loss_fn()
        loss.backward()
        opt.step()
        with torch.no_grad():
            betas.clamp_(-beta_bound, beta_bound)
        if progress is not None and it % 50 == 0:
            progress(it / config.iterations, f"shape fit loss {float(loss.detach()):.2e}")
    with torch.no_grad():
        lengths, height = shape_measurements(body, betas)
        loss1 = float(loss_fn())
        offset = pelvis_offset(body, betas.detach())
    res = {n: float(lengths[i] - target_len[i]) for i, n in enumerate(LIMB_BODIES)}
    return ShapeFit(
        betas=betas.detach().numpy().astype(np.float32),
        bone_residuals=res,
        pelvis_height=float(height),
        pelvis_height_residual=float(height) - HUMANOID_STANDING_PELVIS_HEIGHT,
        pelvis_offset=offset,
        loss_initial=loss0,
        loss_final=loss1,
    )


def pelvis_offset(body: BodyModelLike, betas: torch.Tensor) -> np.ndarray:
    """SMPL pelvis joint minus the humanoid pelvis body (as ``smpl_to_humanoid_bodies`` places it), rest pose, pelvis frame (m).

    Used at retarget time: SMPL pelvis = sim pelvis position + R_sim_pelvis @ offset.
    """
    from padhoi.body.humanoid import smpl_to_humanoid_bodies

    root_rot, local_rot = identity_pose(1, betas.dtype)
    out = body.forward(torch.zeros(1, 3), root_rot, local_rot, betas)
    body_pos, body_quat = smpl_to_humanoid_bodies(out.joints, out.global_rot)
    body_pos = torch.as_tensor(
        np.asarray(body_pos.detach() if hasattr(body_pos, "detach") else body_pos), dtype=torch.float32
    )
    body_quat = torch.as_tensor(
        np.asarray(body_quat.detach() if hasattr(body_quat, "detach") else body_quat), dtype=torch.float32
    )
    from padhoi.geometry.rotations import quat_to_matrix

    r_pelvis = quat_to_matrix(body_quat[0, 0])
    delta = out.joints[0, 0] - body_pos[0, 0]
    return (r_pelvis.T @ delta).numpy().astype(np.float32)


def save_shape(fit: ShapeFit, out_dir) -> None:
    """Write ``betas.npy``, ``pelvis_offset.npy`` and ``shape_fit.json`` into ``out_dir``."""
    import json
    from pathlib import Path

    out = Path(out_dir)
    np.save(out / "betas.npy", fit.betas)
    np.save(out / "pelvis_offset.npy", fit.pelvis_offset)
    (out / "shape_fit.json").write_text(
        json.dumps(
            {
                "betas": fit.betas.tolist(),
                "bone_residuals_m": fit.bone_residuals,
                "pelvis_offset_m": fit.pelvis_offset.tolist(),
                **fit.figures(),
            },
            indent=2,
        )
    )


def load_shape(folder) -> tuple[np.ndarray, np.ndarray]:
    """Read ``(betas (num_betas,), pelvis_offset (3,))`` from a ``body_shape`` artifact folder."""
    from pathlib import Path

    f = Path(folder)
    if not (f / "betas.npy").exists():
        raise FileNotFoundError(
            f"{f}/betas.npy missing: the folder is not a body_shape artifact; run the body_shape stage"
        )
    return np.load(f / "betas.npy"), np.load(f / "pelvis_offset.npy")
