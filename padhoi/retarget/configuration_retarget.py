"""Configs of the retargeting component (docs/paper.md#retargeting): shape fit, coarse retargeter, Mapping+IK,
contact-aware refinement and the quality evaluation. Defaults are the paper's numbers; profiles
(`smoke`, `default`, `paper`) override iteration counts and sizes only.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from padhoi.configuration_base import StrictConfig, location_field


class BodyShapeConfig(StrictConfig):
    """Fit body shape β so bone lengths and pelvis height match the 15-body physics humanoid."""

    iterations: int = Field(300, ge=1, description="Adam iterations of the β fit (count)")
    lr: float = Field(0.05, gt=0, description="Adam learning rate of the β fit (β units per step)")
    beta_reg: float = Field(
        1e-3, ge=0, description="weight of ‖β‖² (keeps β near the mean shape), per m² of residual"
    )
    pelvis_height_weight: float = Field(
        1.0, ge=0, description="weight of the pelvis-height residual relative to bone-length residuals"
    )
    beta_bound: float | None = Field(
        None,
        gt=0,
        description="|β| ≤ bound after each step; None = backend default (anny phenotype offsets 0.5, smplx 3.0)",
    )


class CoarseModelConfig(StrictConfig):
    """AvatarPoser-style coarse retargeter (docs/paper.md#coarse-retargeter): window → Linear → Transformer encoder → 6D heads."""

    window: int = Field(40, ge=4, description="input window length (frames at 30 fps)")
    input_dim: int = Field(270, description="humanoid features per frame (15 bodies × 18)")
    embed_dim: int = Field(256, ge=8, description="token width of the encoder")
    num_layers: int = Field(3, ge=1, description="Transformer encoder layers")
    num_heads: int = Field(8, ge=1, description="attention heads")
    ff_dim: int = Field(
        1024,
        ge=8,
        description="feed-forward width inside each encoder layer (PyTorch default 2048; AvatarPoser 1024)",
    )
    dropout: float = Field(0.1, ge=0, lt=1, description="dropout inside the encoder (probability)")
    supervised_frames: int = Field(
        3, ge=1, description="last frames of each window that are decoded and supervised"
    )
    positional_encoding: bool = Field(
        True,
        description="add a learned per-position embedding (AvatarPoser has none; without it attention is order-blind)",
    )

    @model_validator(mode="after")
    def _check(self) -> CoarseModelConfig:
        if self.embed_dim % self.num_heads:
            raise ValueError(
                f"embed_dim={self.embed_dim} must be divisible by num_heads={self.num_heads}; change one of them"
            )
        if self.supervised_frames > self.window:
            raise ValueError(
                f"supervised_frames={self.supervised_frames} exceeds window={self.window}; lower supervised_frames"
            )
        if self.input_dim != 270:
            raise ValueError(
                f"input_dim={self.input_dim}: the humanoid feature is 15 bodies × 18 = 270; set input_dim=270"
            )
        return self


class AugmentationConfig(StrictConfig):
    """Augmentation of the real SMPL motion used to build paired (humanoid features, SMPL) data."""

    mirror: bool = Field(
        True, description="add the left/right mirrored copy of every clip (MotionRecord.mirror)"
    )
    random_yaw_copies: int = Field(
        0,
        ge=0,
        description="extra copies rotated by a random yaw about +Z (count); 0 by default: features and targets are yaw-invariant",
    )
    perturbed_copies: int = Field(
        2, ge=0, description="extra copies with smooth per-joint rotation noise (count)"
    )
    perturb_max_angle: float = Field(
        0.15,
        ge=0,
        le=0.6,
        description="peak per-joint perturbation angle (rad); small so poses stay within the clip's joint range",
    )
    perturb_smoothing_frames: int = Field(
        15, ge=1, description="width of the temporal smoothing of the perturbation noise (frames)"
    )
    time_warp_factors: tuple[float, ...] = Field(
        (0.8, 1.25), description="playback speed factors of time-warped copies (1 = none)"
    )
    seed: int = Field(0, description="random seed of the augmentation")

    @field_validator("time_warp_factors")
    @classmethod
    def _check_warp(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        for f in v:
            if not 0.25 <= f <= 4.0:
                raise ValueError(
                    f"time_warp_factors entry {f} outside [0.25, 4]; use playback speeds like 0.8 or 1.25"
                )
        return v


class RetargeterTrainConfig(StrictConfig):
    """Training of the coarse retargeter: L = 0.02 L_root + L_pose + L_jpos + 0.5 L_vel (all L1)."""

    model: CoarseModelConfig = Field(default_factory=CoarseModelConfig)
    augmentation: AugmentationConfig = Field(default_factory=AugmentationConfig)
    steps: int = Field(
        400_000, ge=1, description="optimiser steps in total (a resumed run continues to this count)"
    )
    batch_size: int = Field(256, ge=1, description="windows per step")
    lr: float = Field(1e-4, gt=0, description="Adam learning rate")
    lr_milestones: tuple[int, ...] = Field(
        (60_000, 120_000, 180_000, 240_000, 300_000, 360_000),
        description="steps at which the lr is multiplied by lr_gamma",
    )
    lr_gamma: float = Field(0.5, gt=0, le=1, description="step-decay factor of the lr")
    w_root: float = Field(0.02, ge=0, description="weight of L_root (root 6D, L1)")
    w_pose: float = Field(1.0, ge=0, description="weight of L_pose (21-joint 6D, L1)")
    w_jpos: float = Field(1.0, ge=0, description="weight of L_jpos (FK joint positions with fitted β, m, L1)")
    w_vel: float = Field(
        0.5,
        ge=0,
        description="weight of L_vel (FK joint displacement between supervised frames, m/frame, L1)",
    )
    checkpoint_every: int = Field(2_000, ge=1, description="steps between checkpoints (resumable)")
    log_every: int = Field(100, ge=1, description="steps between loss-curve entries")
    holdout_clips: tuple[str, ...] = Field(
        (),
        description="record names (or name prefixes) held out of training for the quality table; empty = the last real clip",
    )
    seed: int = Field(0, description="seed of model init and batch sampling")
    num_threads: int = Field(1, ge=1, description="torch CPU threads")
    checkpoint_dir: str | None = location_field(
        None,
        description="persistent folder for resumable checkpoints (a second run continues); None = <out_dir>/checkpoints only",
    )
    use_shipped: bool = Field(
        False,
        description=(
            "use the shipped model (padhoi/assets/retargeter/) when its manifest's config hash (this section minus "
            "bookkeeping fields) and training-data fingerprint (train clips + fitted β + body model) match; otherwise train. "
            "The shipped files' contents join the artifact key"
        ),
    )
    shipped_dir: str | None = location_field(
        None, description="folder of the shipped retargeter; None = padhoi/assets/retargeter"
    )

    @field_validator("lr_milestones")
    @classmethod
    def _check_milestones(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if list(v) != sorted(v) or any(m <= 0 for m in v):
            raise ValueError(f"lr_milestones={v} must be positive and increasing, e.g. (60000, 120000)")
        return v


class RetargetApplyConfig(StrictConfig):
    """Applying the coarse retargeter to simulator rollouts (sliding windows, batched)."""

    batch_size: int = Field(1024, ge=1, description="windows per forward pass at inference")
    decode_frames: int = Field(
        1,
        ge=1,
        description="frames each window gives (its last ones, ≤ the model's supervised_frames): k = 3 runs 3× fewer "
        "windows (~3.5× the frames/s; BENCHMARKS.md gives the joint difference to k = 1); 1 = one window per frame",
    )
    num_threads: int = Field(1, ge=1, description="torch CPU threads")
    max_episodes: int | None = Field(
        None,
        ge=1,
        description="retarget at most N of the kept episodes, taken round-robin over tasks (None = all)",
    )


class IKConfig(StrictConfig):
    """Mapping+IK baseline: per-frame IK of the 15 mapped joints, no contact terms."""

    iterations: int = Field(300, ge=1, description="Adam iterations (all frames at once)")
    lr: float = Field(0.03, gt=0, description="Adam learning rate (rad-ish per step on 6D parameters)")
    pose_reg: float = Field(
        1e-3,
        ge=0,
        description="weight of ‖local rot − I‖² keeping unobserved DoF (spine twist, wrists) near rest",
    )
    smooth_reg: float = Field(
        0.0, ge=0, description="temporal smoothness weight (0 = strictly per-frame, as the baseline)"
    )


class RefineConfig(StrictConfig):
    """Contact-aware refinement (docs/paper.md#contact-aware-refinement). Every default is the paper's; see padhoi.retarget.refine."""

    strict_tau: float = Field(
        0.02,
        gt=0,
        description="strict-contact band (m): E_close pulls the hand until its nearest vertex is within this of the surface",
    )
    close_tau: float = Field(
        0.12,
        gt=0,
        description="close gate (m): contact frames whose initial hand distance exceeds this get no contact terms",
    )
    skip_below: float = Field(
        -0.15, lt=0, description="frames whose initial hand SDF is below this (m, deep inside) are skipped"
    )
    dilate_frames: int = Field(
        4, ge=0, description="dilation of the simulator contact mask (frames each side)"
    )
    weight_scale: float = Field(0.01, gt=0, description="w = exp(−|φ|/scale) (m) for E_surf")
    close_point: Literal["hand_joint", "nearest_vertex"] = Field(
        "hand_joint",
        description=(
            "point whose φ E_close pulls into the strict band. 'hand_joint' (default, deviation from a literal reading of "
            "docs/paper.md#contact-aware-refinement): the SMPL hand joint 22/23, the point the contact rule reads "
            "(docs/paper.md#contact-metrics). 'nearest_vertex': the nearest hand "
            "vertex; with the anny hand (relaxed fingers curl ~6 cm below the hand joint) a fingertip within 2 cm leaves the "
            "joint outside the 0.05 m contact rule, so refinement could not raise recall"
        ),
    )
    close_joint_max: float | None = Field(
        None,
        gt=0,
        description=(
            "hand-thickness band of E_close with close_point='hand_joint' (m): the joint's target grows with the hand's depth "
            "below it, target = min(strict_tau + φ_joint − φ_nearest, close_joint_max) (depth detached), so the pull stops once "
            "the nearest hand vertex is within strict_tau (fingers not pushed in) but never before the joint is within "
            "close_joint_max (keep it under the 0.05 m contact rule, docs/paper.md#contact-metrics). "
            "None = the fixed band strict_tau for the joint"
        ),
    )
    palm_wrist_only: bool = Field(
        True,
        description=(
            "E_palm turns the palm with the wrist offset only (its gradient into collar/shoulder/elbow is cut; its value is "
            "unchanged). Deviation: E_palm is O(1) while the distance terms are O(cm²), so with every arm joint "
            "free it dominated Adam's step and swung whole arms off the surface to turn the palm (recall dropped)"
        ),
    )
    w_surf: float = Field(3.0, ge=0, description="weight of E_surf")
    w_close: float = Field(1.0, ge=0, description="weight of E_close")
    w_slip: float = Field(1.0, ge=0, description="weight of E_slip")
    w_palm: float = Field(0.5, ge=0, description="weight of E_palm")
    w_plane: float = Field(1.0, ge=0, description="weight of E_plane")
    w_orient: float = Field(0.5, ge=0, description="weight of E_orient")
    hand_pen_clamp: float = Field(
        0.10, gt=0, description="per-vertex penetration depth clamp of the hand term (m)"
    )
    w_hand_pen: float = Field(8.0, ge=0, description="weight of the hand penetration term")
    body_vertices: int = Field(
        2000, ge=1, description="nearest non-hand body vertices per frame in the body penetration term"
    )
    w_body_pen: float = Field(3.0, ge=0, description="weight of the body penetration term")
    clearance: float = Field(0.02, ge=0, description="required SDF margin (m) of the elbow–wrist segment")
    clearance_samples: int = Field(
        4, ge=1, description="points on the elbow→wrist segment (fractions 0..(n-1)/n)"
    )
    w_clearance: float = Field(1.0, ge=0, description="weight of the elbow–wrist clearance term")
    w_smooth: float = Field(3.0, ge=0, description="weight of E_sm (second difference of Δθ, rad²)")
    w_reg: float = Field(0.1, ge=0, description="weight of ‖Δθ‖² (rad²)")
    lr: float = Field(5e-3, gt=0, description="Adam learning rate on Δθ (rad per step)")
    iters_no_contact: int = Field(
        200, ge=0, description="iterations of phase 1 (penetration, smoothness, regulariser)"
    )
    iters_contact: int = Field(400, ge=0, description="iterations of phase 2 (all terms)")
    num_threads: int = Field(1, ge=1, description="torch CPU threads")
    max_episodes: int | None = Field(
        None, ge=1, description="refine at most N episodes, taken round-robin over tasks (None = all)"
    )

    @model_validator(mode="after")
    def _check(self) -> RefineConfig:
        if self.close_joint_max is not None and not self.strict_tau <= self.close_joint_max < self.close_tau:
            raise ValueError(
                f"close_joint_max={self.close_joint_max} must lie in [strict_tau={self.strict_tau}, close_tau={self.close_tau}); e.g. 0.045"
            )
        if self.close_tau <= self.strict_tau:
            raise ValueError(
                f"close_tau={self.close_tau} must exceed strict_tau={self.strict_tau}; e.g. 0.12 and 0.02"
            )
        return self


class RetargetEvalConfig(StrictConfig):
    """Quality table of Mapping+IK / Coarse / Coarse+Refine (docs/paper.md#metrics). Root section `retarget_eval`."""

    contact_threshold: float = Field(
        0.05, gt=0, description="hand joint within this distance of the surface = contact (m)"
    )
    max_episodes: int | None = Field(8, ge=1, description="episodes evaluated (None = all)")
    reference: Literal["sim", "real"] = Field(
        "sim",
        description="'sim' (the paper's Table 4): kept simulator rollouts with hand contact, the simulator's own "
        "hand-object contacts as ground truth (no joint ground truth: MPJPE-style columns stay empty); 'real': the "
        "retargeter's held-out real clips played back on the humanoid (contacts by the 0.05 m rule, joints as truth)",
    )
    decode_frames: int = Field(
        1,
        ge=1,
        description="the Coarse rows' retarget.decode_frames (1 = one window per frame, as retarget runs)",
    )
    ik: IKConfig = Field(default_factory=IKConfig)
    video: bool = Field(
        True, description="write the side-by-side video of the three variants for the first episode"
    )
    video_frames: int = Field(150, ge=1, description="frames of the side-by-side video")
    num_threads: int = Field(1, ge=1, description="torch CPU threads")
