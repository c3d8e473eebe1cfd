"""Configs of the HOI diffusion component: denoiser sizes, schedule, training, sampling, evaluation.

Defaults are the paper/CHOIS values (docs/paper.md#diffusion); the ``smoke`` profile shrinks the model and the
step counts. Recommended overrides are listed in ``PROFILE_RECOMMENDATIONS``.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from padhoi.configuration_base import StrictConfig, location_field
from padhoi.text.configuration_text import TextEncoderConfig


class DenoiserConfig(StrictConfig):
    """Transformer denoiser sizes (paper: d=512, 4 layers, 4 heads, d_k=d_v=256, BPS MLP 3072→512→256)."""

    window: int = Field(120, ge=8, description="Frames per window (paper 120 at 30 fps).")
    use_contacts: bool = Field(
        False, description="Model the 4 contact channels too (220-d frames instead of 216)."
    )
    d_model: int = Field(512, ge=8, description="Transformer width (tokens).")
    num_layers: int = Field(4, ge=1, description="Transformer encoder layers (full self-attention).")
    num_heads: int = Field(4, ge=1, description="Attention heads.")
    head_dim: int = Field(
        256, ge=4, description="Per-head key/value size d_k = d_v (paper 256; H·d_k need not equal d_model)."
    )
    ff_dim: int = Field(1024, ge=8, description="Feed-forward hidden size per layer.")
    dropout: float = Field(0.1, ge=0.0, lt=1.0, description="Dropout probability in the transformer.")
    bps_points: int = Field(1024, ge=1, description="BPS basis points per object (input 3·N deltas, metres).")
    bps_hidden: int = Field(512, ge=1, description="BPS MLP hidden width (paper 512).")
    bps_dim: int = Field(256, ge=1, description="BPS feature size concatenated to every frame (paper 256).")
    text_dim: int = Field(
        384, ge=1, description="Text embedding size fed to the model (MiniLM 384, CLIP 512)."
    )

    @property
    def feature_dim(self) -> int:
        return 220 if self.use_contacts else 216


class ScheduleConfig(StrictConfig):
    num_steps: int = Field(1000, ge=2, description="Diffusion steps T of the cosine schedule (paper 1,000).")
    cosine_s: float = Field(0.008, gt=0.0, description="Offset s of the cosine schedule (Nichol & Dhariwal).")
    max_beta: float = Field(0.999, gt=0.0, le=0.9999, description="Clip for β_t.")


class TrainConfig(StrictConfig):
    steps: int = Field(200_000, ge=1, description="Optimiser steps (each = grad_accum micro-batches).")
    batch_size: int = Field(32, ge=1, description="Micro-batch size (windows).")
    grad_accum: int = Field(2, ge=1, description="Micro-batches accumulated per optimiser step.")
    lr: float = Field(2e-4, gt=0.0, description="Adam learning rate.")
    ema_decay: float = Field(0.995, ge=0.0, lt=1.0, description="EMA decay per optimiser step.")
    ema_start: int = Field(
        0, ge=0, description="Optimiser step after which EMA averaging starts (copy before)."
    )
    precision: Literal["auto", "fp32", "bf16"] = Field(
        "auto",
        description="Autocast dtype: 'auto' = bf16 on CUDA with bf16 support and on CPUs with AMX/avx512_bf16, else fp32.",
    )
    device: str = Field(
        "auto", description="'auto' (cuda if available else cpu), 'cpu', 'cuda', 'cuda:1', ..."
    )
    num_workers: int = Field(0, ge=0, description="DataLoader workers (spawned).")
    w_contact: float = Field(
        1.0, ge=0.0, description="Weight of L_contact (contact channels vs labels; CHOIS release 1)."
    )
    w_fk: float = Field(
        0.5,
        ge=0.0,
        description="Weight of L_fk (FK of predicted rotations on hands and feet, m; CHOIS release 0.5).",
    )
    w_obj: float = Field(
        1.0,
        ge=0.0,
        description="Weight of L_obj (object surface points posed by predicted vs true pose, m; CHOIS 1).",
    )
    obj_points: int = Field(100, ge=1, description="Object surface points per batch in L_obj (CHOIS 100).")
    checkpoint_every: int = Field(1000, ge=1, description="Optimiser steps between resumable checkpoints.")
    log_every: int = Field(50, ge=1, description="Optimiser steps between loss log points.")
    checkpoint_dir: str | None = location_field(
        None,
        description="Folder for resumable checkpoints (outside the artifact, survives a killed run); None = <out>/checkpoints.",
    )
    overlap_condition_prob: float = Field(
        0.25,
        ge=0.0,
        le=1.0,
        description="Probability that a training window also gets its first `overlap` frames as full-state conditions "
        "(teaches the long-horizon overlap constraint).",
    )
    overlap: int = Field(10, ge=1, description="Overlap frames used by overlap_condition_prob (CHOIS 10).")
    last_xy_only_prob: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="Probability that a training window's last-frame object condition is xy only instead of xyz, as "
        "in every long-horizon window but the last (padhoi.diffusion.train.training_conditions).",
    )
    last_free_prob: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="Of the windows drawn xy-only at the last frame, the probability that the last frame carries no "
        "object condition at all — the long-horizon sampler's default for every window but the last "
        "(sampling.condition_window_end = 'final_only').",
    )
    short_window_prob: float = Field(
        0.2,
        ge=0.0,
        le=1.0,
        description="Probability that a training window is cut to a random shorter valid length (its conditions "
        "rebuilt for that length), as the padded last long-horizon window is.",
    )
    window_stride: int | None = Field(
        None,
        ge=1,
        description="Frames between the starts of training windows cut from an episode; None = the loader's "
        "default (window // 4). Smaller = more (overlapping) windows from few clips.",
    )
    max_norm_windows: int = Field(20_000, ge=1, description="Windows sampled to fit the feature normaliser.")
    seed: int = Field(0, description="Training seed.")


class GuidanceConfig(StrictConfig):
    """Guidance during denoising (``padhoi.diffusion.guidance``): which terms, how strong, at how many final steps."""

    steps: int = Field(
        2,
        ge=1,
        description="Final sampling steps that get one guidance step each (CHOIS: the last 9 of 1,000 DDPM).",
    )
    scale: float = Field(1e3, gt=0.0, description="x0 ← x0 − scale·β̃_t·∇loss (CHOIS 1e3).")
    w_contact: float = Field(
        1e3, ge=0.0, description="Palms to the object surface on predicted-contact frames."
    )
    w_consistency: float = Field(
        1e3, ge=0.0, description="Palms fixed in the object frame across contact frames."
    )
    w_floor_object: float = Field(1e4, ge=0.0, description="Object surface points above the floor.")
    w_feet_floor: float = Field(1e3, ge=0.0, description="Lower toe at toe_height (feet on the floor).")
    w_penetration: float = Field(
        1e3, ge=0.0, description="Wrists and hands outside the object (not in CHOIS)."
    )
    w_waypoint: float = Field(1e3, ge=0.0, description="Object centre at its conditions (not in CHOIS).")
    contact_on: float = Field(
        0.95, ge=0.0, le=1.0, description="Predicted contact above which a hand is in contact."
    )
    contact_margin: float = Field(
        0.02, ge=0.0, description="Palm-to-surface distance counted as touching (m)."
    )
    toe_height: float = Field(0.02, ge=0.0, description="Toe joint height of a foot on the floor (m).")


class SamplingConfig(StrictConfig):
    method: Literal["ddpm", "ddim"] = Field(
        "ddim", description="'ddpm' (all T steps) or 'ddim' (ddim_steps)."
    )
    ddim_steps: int = Field(50, ge=1, description="DDIM steps (≤ schedule.num_steps).")
    ddim_eta: float = Field(
        0.0, ge=0.0, le=1.0, description="DDIM η: 0 deterministic, 1 = DDPM posterior noise."
    )
    seed: int = Field(0, description="Sampling seed.")
    inpaint: bool = Field(
        False,
        description="Long horizon: also hard-inpaint the start state, waypoints and final object position into every "
        "denoising step (they are model inputs either way; the overlap frames are always inpainted, as CHOIS).",
    )
    batch_size: int = Field(32, ge=1, description="Windows sampled together.")
    precision: Literal["fp32", "bf16"] = Field(
        "fp32",
        description="Generation: the denoiser's forwards in fp32 or under bfloat16 autocast (CPU with AVX-512 BF16 or "
        "a GPU: ~2.8x faster per window at batch 16, max deviation ~1e-2 in normalised units; BENCHMARKS.md). "
        "Evaluation always samples in fp32.",
    )
    overlap: int = Field(10, ge=1, description="Long horizon: overlap frames between windows (CHOIS 10).")
    seam_blend: int = Field(
        10,
        ge=0,
        description="Long horizon: frames after each seam over which the model's jump away from the injected overlap "
        "is faded out (cosine, padhoi.diffusion.long_horizon.blend_seam); 0 = plain hard-constraint stitching.",
    )
    condition_window_end: Literal["all", "final_only"] = Field(
        "final_only",
        description="Long horizon: 'all' gives every window's last frame the densified path's object xy (CHOIS); "
        "'final_only' (default) conditions only the sequence's last frame — user waypoints stay hard constraints either "
        "way. Measured over 5 seeds: raw seam 0.685 -> 0.472 m, faded seam 0.263 -> 0.043 m, within-window max "
        "unchanged (a mask pattern training does not draw; BENCHMARKS.md).",
    )
    window_boundaries: Literal["fixed", "avoid_conditions"] = Field(
        "fixed",
        description="Long horizon: 'fixed' stride window−overlap; 'avoid_conditions' starts each window early enough "
        "that no overlap frame is one the previous window conditions (padhoi.diffusion.long_horizon.plan_window_starts; "
        "lower raw seam and within-window jumps, may add a window, but raises the within-window max when seam_blend > 0; "
        "BENCHMARKS.md).",
    )


class DiffusionConfig(StrictConfig):
    """The ``diffusion`` stage section (train on the shards artifact)."""

    model: DenoiserConfig = Field(default_factory=DenoiserConfig)
    schedule: ScheduleConfig = Field(default_factory=ScheduleConfig)
    train: TrainConfig = Field(default_factory=TrainConfig)
    sampling: SamplingConfig = Field(default_factory=SamplingConfig)
    text: TextEncoderConfig = Field(default_factory=TextEncoderConfig)
    train_split: str = Field("train", description="Dataset split the model trains on.")

    @model_validator(mode="before")
    @classmethod
    def _text_dim_from_encoder(cls, data: Any) -> Any:
        """``model.text_dim`` left unset follows the text encoder (``text.kind = "auto"`` may resolve to either)."""
        if not isinstance(data, dict):
            return data
        model = data.get("model", {})
        if isinstance(model, dict) and "text_dim" not in model:
            text = data.get("text", {})
            text = (
                text if isinstance(text, TextEncoderConfig) else TextEncoderConfig.model_validate(text or {})
            )
            data = {**data, "model": {**model, "text_dim": text.embedding_dim}}
        return data

    @model_validator(mode="after")
    def _consistent(self) -> DiffusionConfig:
        if self.sampling.ddim_steps > self.schedule.num_steps:
            raise ValueError(
                f"sampling.ddim_steps ({self.sampling.ddim_steps}) must be <= schedule.num_steps ({self.schedule.num_steps})"
            )
        want = self.text.embedding_dim
        if self.model.text_dim != want:
            raise ValueError(
                f"model.text_dim={self.model.text_dim} but text.kind={self.text.kind!r} gives {want}-d embeddings; "
                f"set model.text_dim={want}"
            )
        if self.sampling.overlap >= self.model.window:
            raise ValueError(
                f"sampling.overlap ({self.sampling.overlap}) must be < model.window ({self.model.window})"
            )
        if self.train.overlap_condition_prob > 0 and self.train.overlap != self.sampling.overlap:
            raise ValueError(
                f"train.overlap ({self.train.overlap}) must equal sampling.overlap ({self.sampling.overlap}): "
                "the model is taught the overlap the long-horizon sampler injects"
            )
        return self


class EvaluateConfig(StrictConfig):
    """The ``evaluate`` stage section."""

    seen_split: str = Field("val", description="Held-out split of seen objects (dataset split name).")
    unseen_split: str = Field(
        "test_unseen", description="Held-out split of unseen objects (dataset split name)."
    )
    method: Literal["ddpm", "ddim"] = Field("ddim", description="Sampler used for evaluation.")
    ddim_steps: int = Field(50, ge=1, description="DDIM steps when method='ddim'.")
    seed: int = Field(0, description="Fixed sampling seed.")
    inpaint: bool = Field(
        False,
        description="Hard-inpaint the conditions (start pose, waypoints, end) into every denoising step. False "
        "(CHOIS's protocol): they enter the model as inputs only, so T_s/T_e/T_xy measure the model.",
    )
    batch_size: int = Field(32, ge=1, description="Windows sampled together.")
    max_windows: int | None = Field(
        None, ge=1, description="Cap on evaluated windows per object group (None = all)."
    )
    contact_threshold: float = Field(
        0.05, gt=0.0, description="Hand-object contact distance (m), CHOIS 0.05."
    )
    zero_division: Literal["zero", "one", "skip"] = Field(
        "zero", description="Contact precision/recall with 0/0 (see padhoi.metrics.contact)."
    )
    hand_vertices: bool = Field(
        True,
        description="Skin the body (shared 'body' section) for P_hand on hand vertices; False uses the 2 hand joints.",
    )
    guidance: GuidanceConfig = Field(
        default_factory=GuidanceConfig, description="Guidance weights of the guided rows (guidance_rows)."
    )
    guidance_rows: Literal["none", "all", "per_term"] = Field(
        "all",
        description="Also sample the seen windows guided, same seeds: 'all' terms together; 'per_term' also each "
        "term alone (results.json 'guidance', results.md's guidance table); 'none' skips it.",
    )
    device: str = Field("auto", description="'auto', 'cpu' or 'cuda'.")


PROFILE_RECOMMENDATIONS: dict[str, dict] = {
    # smoke: measured 17 s for `diffusion` (300 steps, 1 CPU thread, fp32 — bf16 autocast is slower at this
    # size) + < 1 s `evaluate` (2 windows, joints) / ~7 s with hand vertices (16 windows) on the 2 real clips.
    "smoke": {
        "diffusion": {
            "model": {
                "d_model": 64,
                "num_layers": 2,
                "num_heads": 2,
                "head_dim": 32,
                "ff_dim": 128,
                "bps_hidden": 64,
                "bps_dim": 32,
            },
            "schedule": {"num_steps": 100},
            "train": {
                "steps": 300,
                "batch_size": 8,
                "lr": 1e-3,
                "checkpoint_every": 100,
                "log_every": 10,
                "precision": "fp32",
            },
            "sampling": {"ddim_steps": 10},
        },
        "evaluate": {"ddim_steps": 10, "max_windows": 16, "hand_vertices": False},
    },
    "default": {"diffusion": {"train": {"steps": 20_000}}, "evaluate": {}},
    "paper": {"diffusion": {"train": {"steps": 200_000}}, "evaluate": {"method": "ddim", "ddim_steps": 50}},
}
