"""Config of the ``shards`` stage: store geometry, which episodes go in, splits and real/sim mixing.

Frames are kinematic frames at ``fps`` (30 by default, docs/conventions.md#frames-and-units); lengths are in frames.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from padhoi.configuration_base import StrictConfig


class MixConfig(StrictConfig):
    """How the training set combines real and simulated episodes.

    ``union``: every real and every sim training episode. ``substitute``: a fixed budget of
    ``budget`` training episodes (default: the number of real training episodes) of which a
    fraction ``sim_fraction`` is simulated, the rest real — the paper's 0/30/50/80 % ablation.
    Sampling is deterministic given ``SplitConfig.seed``.
    """

    mode: Literal["union", "substitute"] = Field(
        "union", description="'union' (real ∪ sim) or 'substitute' (fixed budget)."
    )
    sim_fraction: float = Field(
        0.0, ge=0.0, le=1.0, description="substitute: fraction of the budget that is sim (0..1)."
    )
    budget: int | None = Field(
        None,
        ge=1,
        description="substitute: training episodes in total; None = number of real training episodes.",
    )
    on_shortage: Literal["cap", "error"] = Field(
        "cap",
        description="substitute: when a source has fewer episodes than asked, 'cap' uses what exists "
        "(recorded in the figures) or 'error' stops.",
    )


class SplitConfig(StrictConfig):
    """Object-level seen/unseen splits plus an episode-level validation split of seen objects.

    An episode is ``test_unseen`` when its object's library split is ``unseen`` or its id is in
    ``unseen_objects``; such objects never reach ``train`` or ``val``.
    """

    seed: int = Field(0, description="Seed of every random choice in splitting and mixing.")
    unseen_objects: tuple[str, ...] = Field(
        (), description="Extra object ids held out as unseen (beyond the library's split)."
    )
    val_fraction: float = Field(
        0.1, ge=0.0, lt=1.0, description="Fraction of seen-object episodes held out for validation."
    )
    mix: MixConfig = Field(default_factory=MixConfig, description="Real/sim mixing of the training split.")


class ShardsConfig(StrictConfig):
    """The ``shards`` stage: Zarr v3 episode store + Parquet manifest + stats (padhoi/dataset/stage.py)."""

    include_sim: bool = Field(
        True, description="Take simulated episodes (False = the real-only dataset of Tables 2-3)."
    )
    sim_stage: Literal["refine", "retarget"] = Field(
        "refine",
        description="Where the simulated episodes come from: 'refine' (Coarse+Refine) or 'retarget' (Coarse-only, the "
        "paper's Table 3 ablation).",
    )
    include_real: bool = Field(True, description="Take real clips from the motions artifact.")
    fps: float = Field(
        30.0,
        gt=0,
        description="Frame rate (Hz) of the dataset; records at another rate are resampled (MotionRecord.resample).",
    )
    min_length: int = Field(16, ge=1, description="Episodes shorter than this (frames) are skipped.")
    max_length: int | None = Field(
        None,
        ge=1,
        description="Longer episodes are cut into pieces of at most this many frames; None = keep.",
    )
    chunk_frames: int = Field(256, ge=1, description="Frames per compressed Zarr chunk.")
    shard_frames: int = Field(
        4096, ge=1, description="Frames per shard file (multiple of chunk_frames) = one writer's unit."
    )
    writers: int = Field(
        1, ge=1, le=64, description="Parallel shard writer processes (spawn); 1 = in process."
    )
    compression_level: int = Field(3, ge=0, le=22, description="Zstd level of the Zarr chunks.")
    stats_window: int = Field(
        120, ge=2, description="Window (frames) of the canonicalised training windows the stats use."
    )
    stats_stride: int = Field(30, ge=1, description="Stride (frames) between those windows.")
    std_floor: float = Field(
        1e-3, gt=0, description="Lower bound of each feature's std (avoids dividing by ~0)."
    )
    contact_threshold_m: float = Field(
        0.05,
        gt=0,
        description="Hand-to-object-surface distance (m) that counts as contact when a record has no labels.",
    )
    split: SplitConfig = Field(default_factory=SplitConfig, description="Splits and mixing.")

    @model_validator(mode="after")
    def _check_geometry(self) -> ShardsConfig:
        if self.shard_frames % self.chunk_frames:
            raise ValueError(
                f"shards.shard_frames={self.shard_frames} must be a multiple of shards.chunk_frames="
                f"{self.chunk_frames}; e.g. set shard_frames={self.chunk_frames * 16}"
            )
        if not (self.include_real or self.include_sim):
            raise ValueError("shards.include_real and shards.include_sim are both false; enable at least one")
        if self.max_length is not None and self.max_length < self.min_length:
            raise ValueError(
                f"shards.max_length={self.max_length} < shards.min_length={self.min_length}; raise max_length"
            )
        return self
