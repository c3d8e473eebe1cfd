"""Open default body: ``anny`` (rig ``game_engine``; Apache-2.0 code, CC0 MakeHuman data) as SMPL-22.

Only anny's shape space is used (rest mesh + bone heads as linear blendshapes of its phenotype
coefficients, and its skinning weights); posing is padhoi's own SMPL-style FK/LBS
(:mod:`padhoi.body.kinematic`), so the skinning is dense-batched torch and no warp kernel runs.

**Frames.** anny's native frame is Z-up, facing -Y, left +X: ``v_anny = A @ v_canonical`` with
``A = ANNY_FROM_CANONICAL``; padhoi's canonical frame is Z-up, facing +X, left +Y.

**Bone mapping** (``SMPL_TO_ANNY_BONE``, SMPL joint = head of the anny bone)::

    pelvis pelvis | l/r_hip thigh_l/r | spine1 spine_01 | l/r_knee calf_l/r | spine2 spine_02
    l/r_ankle foot_l/r | spine3 spine_03 | l/r_foot ball_l/r | neck neck_01 | l/r_collar clavicle_l/r
    head head | l/r_shoulder upperarm_l/r | l/r_elbow lowerarm_l/r | l/r_wrist hand_l/r
    l/r_hand (22/23) middle_01_l/r (middle-finger base, as CHOIS's SMPL-X joints)

Skinning weights of unmapped bones (fingers, ``Root``) go to the nearest mapped ancestor (wrist,
pelvis), i.e. the hands are rigid and flat.

**Rest-pose correction.** anny's rest mesh is an A-pose (arms ~48° down, forearms bent forward).
SMPL's convention is: identity local rotations = T-pose. For each shape we compute fixed local
corrections ``C`` for the shoulders, elbows and wrists (smallest rotations that bring upper arm,
forearm and hand, in turn, onto the horizontal lateral direction ``(0, ±1, 0)`` tilted down by
``anny_tpose_arm_drop_deg``), pose anny's A-pose mesh by ``C`` with LBS, and use that T-pose mesh
and its joints as the rest state. Every other joint keeps anny's rest orientation (legs, spine and
head are already straight), with joint frames aligned to the canonical frame.

**Betas** = anny phenotype values minus 0.5 for ``BodyConfig.anny_phenotypes`` (in that order,
e.g. gender, age, muscle, weight, height, proportions; phenotype = 0.5 + beta, clamped to [0, 1]
by anny); betas = 0 is anny's average body.
"""

from __future__ import annotations

import math
import os

import numpy as np
import torch

from padhoi.body.configuration_body import BodyConfig
from padhoi.body.constants import NUM_SMPL_BODY_JOINTS, SMPL_JOINT_NAMES
from padhoi.body.kinematic import BodyModel, forward_kinematics, linear_blend_skinning

ANNY_FROM_CANONICAL = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
SMPL_TO_ANNY_BONE: tuple[str, ...] = (
    "pelvis",
    "thigh_l",
    "thigh_r",
    "spine_01",
    "calf_l",
    "calf_r",
    "spine_02",
    "foot_l",
    "foot_r",
    "spine_03",
    "ball_l",
    "ball_r",
    "neck_01",
    "clavicle_l",
    "clavicle_r",
    "head",
    "upperarm_l",
    "upperarm_r",
    "lowerarm_l",
    "lowerarm_r",
    "hand_l",
    "hand_r",
    "middle_01_l",
    "middle_01_r",
)
# (shoulder, elbow, wrist, hand joint, lateral sign) per side
_ARM_CHAINS = ((16, 18, 20, 22, 1.0), (17, 19, 21, 23, -1.0))


def rotation_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Smallest rotation ``(..., 3, 3)`` taking direction ``a (..., 3)`` onto ``b (..., 3)`` (not antiparallel)."""
    a = a / a.norm(dim=-1, keepdim=True)
    b = b / b.norm(dim=-1, keepdim=True)
    v = torch.linalg.cross(a, b, dim=-1)
    c = (a * b).sum(-1)[..., None, None]
    z = torch.zeros_like(v[..., 0])
    k = torch.stack([z, -v[..., 2], v[..., 1], v[..., 2], z, -v[..., 0], -v[..., 1], v[..., 0], z], -1)
    k = k.unflatten(-1, (3, 3))
    eye = torch.eye(3, dtype=a.dtype).expand(k.shape)
    return eye + k + k @ k / (1.0 + c).clamp_min(1e-6)


def quiet_warp() -> None:
    """Initialise NVIDIA Warp (anny's skinning kernels) without its start-up banner and, on machines without a CUDA
    driver, without the C-level "Could not find or load the NVIDIA CUDA driver" line it writes to stderr (file
    descriptor 2, muted for the ``wp.init()`` call only). ``PADHOI_VERBOSE=1`` or ``PADHOI_DEBUG=1`` keeps both."""
    if os.environ.get("PADHOI_VERBOSE") == "1" or os.environ.get("PADHOI_DEBUG") == "1":
        return
    try:
        import warp as wp
    except ImportError:
        return
    wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)
    import sys

    sys.stderr.flush()
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        wp.init()  # idempotent: anny's own wp.init() calls find it done
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def build_anny_model(cfg: BodyConfig):
    """Construct ``anny.Anny(rig=cfg.anny_rig)``, building into ``cfg.cache_dir`` on first use (~1 min, ~1.7 GB)."""
    os.makedirs(cfg.cache_dir, exist_ok=True)
    os.environ["ANNY_CACHE_DIR"] = cfg.cache_dir
    quiet_warp()
    import anny
    import anny.paths

    anny.paths.set_anny_cache_path(cfg.cache_dir)
    default = ("gender", "age", "muscle", "weight", "height", "proportions")
    phenotypes = "default" if set(cfg.anny_phenotypes) <= set(default) else "all"
    try:
        return anny.Anny(rig=cfg.anny_rig, phenotypes=phenotypes)
    except Exception as exc:
        raise RuntimeError(
            f"body.backend='anny': building anny rig {cfg.anny_rig!r} into body.cache_dir={cfg.cache_dir} failed "
            f"({type(exc).__name__}: {exc}); the first build needs ~1.7 GB RAM and ~0.8 GB disk"
        ) from exc


class AnnyBody(BodyModel):
    """anny ``game_engine`` rig as an SMPL-22 body (see module docstring)."""

    backend_name = "anny"

    def __init__(
        self,
        anny_model,
        phenotype_names: tuple[str, ...],
        arm_drop_deg: float = 0.0,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        self.dtype = dtype
        self._anny = anny_model
        labels = list(anny_model.bone_labels)
        missing = [b for b in SMPL_TO_ANNY_BONE if b not in labels]
        if missing:
            raise ValueError(f"body.anny_rig: anny rig lacks bones {missing}; use rig 'game_engine'")
        self._model_phenotypes = list(anny_model.phenotype_labels)
        self._beta_slots = [self._model_phenotypes.index(n) for n in phenotype_names]
        self.phenotype_names = tuple(phenotype_names)
        self.num_betas = len(phenotype_names)
        a = torch.as_tensor(ANNY_FROM_CANONICAL, dtype=torch.float64)
        # canonical (row vectors): v_c = v_a @ A
        self._v_template = (anny_model.template_vertices.detach().double() @ a).to(dtype)
        self._v_dirs = (anny_model.blendshapes.detach().double() @ a).to(dtype)  # (C, V, 3)
        bone_idx = torch.as_tensor([labels.index(b) for b in SMPL_TO_ANNY_BONE])
        self._j_template = (anny_model.template_bone_heads.detach().double()[bone_idx] @ a).to(dtype)
        self._j_dirs = (anny_model.bone_heads_blendshapes.detach().double()[:, bone_idx] @ a).to(dtype)
        # skinning weights: anny bone -> nearest mapped ancestor among the 22 rotating joints
        parents = list(anny_model.bone_parents)
        mapped = {labels.index(b): j for j, b in enumerate(SMPL_TO_ANNY_BONE[:NUM_SMPL_BODY_JOINTS])}
        owner = []
        for b in range(len(labels)):
            k = b
            while k not in mapped and k >= 0:
                k = parents[k]
            owner.append(mapped.get(k, 0))  # 'Root' (above the pelvis in the tree) -> pelvis
        vw = anny_model.vertex_bone_weights.detach().double()
        vi = anny_model.vertex_bone_indices.detach().long()
        owner_t = torch.as_tensor(owner)
        w = torch.zeros(vw.shape[0], NUM_SMPL_BODY_JOINTS, dtype=torch.float64)
        w.scatter_add_(1, owner_t[vi], vw)
        w = w / w.sum(-1, keepdim=True).clamp_min(1e-12)
        self.weights = w.to(dtype)
        self.faces = anny_model.get_triangular_faces().detach().long()
        self._drop = math.radians(arm_drop_deg)
        self._mean_cache: tuple[torch.Tensor, torch.Tensor] | None = None
        self._mean_joint_cache: torch.Tensor | None = None
        self._vertex_sets = None

    @classmethod
    def from_config(cls, cfg: BodyConfig) -> AnnyBody:
        model = build_anny_model(cfg)
        dtype = torch.float64 if cfg.dtype == "float64" else torch.float32
        return cls(model, cfg.anny_phenotypes, cfg.anny_tpose_arm_drop_deg, dtype)

    # ------------------------------------------------------------------ shape
    def _coeffs(self, betas: torch.Tensor) -> torch.Tensor:
        lead = betas.shape[:-1]
        flat = betas.reshape(-1, self.num_betas).double()
        cols = [torch.full_like(flat[:, 0], 0.5)] * len(self._model_phenotypes)
        for k, slot in enumerate(self._beta_slots):
            cols[slot] = 0.5 + flat[:, k]
        phen = torch.stack(cols, -1)
        zeros = torch.zeros(flat.shape[0], 0, dtype=torch.float64)
        coeffs = self._anny._get_phenotype_blendshape_coefficients(phen, zeros, zeros)
        return coeffs.to(self.dtype).reshape(*lead, -1)

    def _arm_corrections(self, joints_a: torch.Tensor) -> torch.Tensor:
        """Local corrections ``(..., 21, 3, 3)`` taking anny's A-pose to the T-pose (identity elsewhere)."""
        lead = joints_a.shape[:-2]
        eye = torch.eye(3, dtype=self.dtype)
        local = [eye.expand(*lead, 3, 3)] * 21
        cd, sd = math.cos(self._drop), math.sin(self._drop)
        for sh, el, wr, hd, sign in _ARM_CHAINS:
            target = torch.tensor([0.0, sign * cd, -sd], dtype=self.dtype).expand(*lead, 3)
            g_sh = rotation_between(joints_a[..., el, :] - joints_a[..., sh, :], target)
            d2 = (g_sh @ (joints_a[..., wr, :] - joints_a[..., el, :])[..., None])[..., 0]
            g_el = rotation_between(d2, target) @ g_sh
            d3 = (g_el @ (joints_a[..., hd, :] - joints_a[..., wr, :])[..., None])[..., 0]
            g_wr = rotation_between(d3, target) @ g_el
            local[sh - 1] = g_sh
            local[el - 1] = g_sh.transpose(-1, -2) @ g_el
            local[wr - 1] = g_el.transpose(-1, -2) @ g_wr
        return torch.stack(local, -3)

    def _shaped(self, betas, with_vertices):
        if betas is None:
            if with_vertices:
                if self._mean_cache is None:
                    with torch.no_grad():
                        self._mean_cache = self._shaped_from(
                            torch.zeros(self.num_betas, dtype=self.dtype), True
                        )
                return self._mean_cache
            if self._mean_joint_cache is None:
                with torch.no_grad():
                    self._mean_joint_cache = self._shaped_from(
                        torch.zeros(self.num_betas, dtype=self.dtype), False
                    )[1]
            return None, self._mean_joint_cache
        return self._shaped_from(betas, with_vertices)

    def _shaped_from(self, betas: torch.Tensor, with_vertices: bool):
        coeffs = self._coeffs(betas)  # (..., C)
        joints_a = self._j_template + torch.einsum("...c,cjd->...jd", coeffs, self._j_dirs)
        corr = self._arm_corrections(joints_a)
        eye = torch.eye(3, dtype=self.dtype).expand(*joints_a.shape[:-2], 3, 3)
        joints_t, g = forward_kinematics(joints_a, joints_a[..., 0, :], eye, corr)
        if not with_vertices:
            return None, joints_t
        verts_a = self._v_template + torch.einsum("...c,cvd->...vd", coeffs, self._v_dirs)
        verts_t = linear_blend_skinning(verts_a, joints_a, self.weights, joints_t, g)
        return verts_t, joints_t


assert len(SMPL_TO_ANNY_BONE) == len(SMPL_JOINT_NAMES)

__all__ = ["AnnyBody", "SMPL_TO_ANNY_BONE", "ANNY_FROM_CANONICAL", "build_anny_model", "rotation_between"]
