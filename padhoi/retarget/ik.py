"""Mapping+IK baseline (the paper's comparison row): map the 15 humanoid body origins onto their SMPL
joints (``HUMANOID_TO_SMPL``) and solve per-frame inverse kinematics, no contact terms.

Unknowns per frame: root rotation (6D) and 21 local rotations (6D), initialised at the T-pose
(identity; the humanoid and SMPL canonical frames coincide) with the root from the humanoid
pelvis quaternion. The pelvis joint is fixed at the humanoid pelvis plus the fitted pelvis offset.
Loss = mean_t mean_b ‖FK_b − target_b‖² + pose_reg · mean ‖6D − 6D(I)‖² (+ optional temporal
smoothness, 0 by default so frames stay independent). All frames are solved in one batched Adam run.
β is fixed during the solve, so the shape's rest joints (``body.rest_joints``, the costly part of
``BodyModel.forward`` for shape-blendshape backends such as anny) are computed once per call and
every iteration runs only :func:`padhoi.body.kinematic.forward_kinematics` (same result as
``forward_at_pelvis``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from padhoi.body.constants import HUMANOID_TO_SMPL
from padhoi.body.kinematic import forward_kinematics
from padhoi.geometry.rotations import matrix_to_rot6d, quat_to_matrix, rot6d_to_matrix
from padhoi.retarget.body_utils import BodyModelLike, pelvis_rest_offset
from padhoi.retarget.configuration_retarget import IKConfig


@dataclass
class PoseSolution:
    """SMPL-22 pose: ``pelvis (T,3)`` world, ``root_rot (T,3,3)``, ``local_rot (T,21,3,3)``, ``joints (T,24,3)``."""

    pelvis: torch.Tensor
    root_rot: torch.Tensor
    local_rot: torch.Tensor
    joints: torch.Tensor


def sim_pelvis_position(
    body_pos: torch.Tensor, body_quat: torch.Tensor, pelvis_offset: torch.Tensor
) -> torch.Tensor:
    """SMPL pelvis joint ``(T,3)`` = humanoid pelvis origin + R_pelvis @ fitted offset (pelvis frame, m)."""
    return body_pos[:, 0] + (quat_to_matrix(body_quat[:, 0]) @ pelvis_offset[:, None])[..., 0]


def mapping_ik(
    body: BodyModelLike,
    betas: np.ndarray | torch.Tensor,
    pelvis_offset: np.ndarray | torch.Tensor,
    body_pos: np.ndarray | torch.Tensor,
    body_quat: np.ndarray | torch.Tensor,
    config: IKConfig,
) -> PoseSolution:
    """Per-frame IK of the mapped humanoid joints: ``body_pos (T,15,3)``, ``body_quat (T,15,4)`` world."""
    f = torch.float32
    pos = torch.as_tensor(np.asarray(body_pos), dtype=f)
    quat = torch.as_tensor(np.asarray(body_quat), dtype=f)
    b = torch.as_tensor(np.asarray(betas), dtype=f)
    pelvis = sim_pelvis_position(pos, quat, torch.as_tensor(np.asarray(pelvis_offset), dtype=f))
    t = pos.shape[0]
    targets = pos.clone()
    targets[:, 0] = pelvis
    idx = torch.tensor(HUMANOID_TO_SMPL)
    eye6 = matrix_to_rot6d(torch.eye(3, dtype=f))
    root6 = matrix_to_rot6d(quat_to_matrix(quat[:, 0])).clone().requires_grad_(True)
    local6 = eye6.expand(t, 21, 6).clone().requires_grad_(True)
    offset = pelvis_rest_offset(body, b)
    with torch.no_grad():
        rest = body.rest_joints(b)  # (24, 3) in the body's dtype; fixed: β does not change during IK
    body_dtype = rest.dtype
    root_trans = (pelvis - offset).to(body_dtype)

    def fk(root: torch.Tensor, local: torch.Tensor) -> torch.Tensor:
        """Joints ``(T, 24, 3)`` with the pelvis joint at ``pelvis`` (= ``forward_at_pelvis(...)[0]``)."""
        return forward_kinematics(rest, root_trans, root.to(body_dtype), local.to(body_dtype))[0]

    opt = torch.optim.Adam([root6, local6], lr=config.lr)
    for _ in range(config.iterations):
        joints = fk(rot6d_to_matrix(root6), rot6d_to_matrix(local6))
        loss = ((joints[:, idx] - targets) ** 2).sum(-1).mean() + config.pose_reg * (
            (local6 - eye6) ** 2
        ).mean()
        if config.smooth_reg > 0 and t > 2:
            loss = loss + config.smooth_reg * ((local6[2:] - 2 * local6[1:-1] + local6[:-2]) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        root, local = rot6d_to_matrix(root6), rot6d_to_matrix(local6)
        joints = fk(root, local)
    return PoseSolution(pelvis, root.detach(), local.detach(), joints.detach())
