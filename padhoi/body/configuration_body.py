"""Config of the kinematic SMPL-22 body model (the root config's shared ``body`` section)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from padhoi.configuration_base import StrictConfig, location_field
from padhoi.paths import cache_root


def default_anny_cache_dir() -> str:
    """``$PADHOI_CACHE_DIR/anny`` if set, else ``~/.cache/padhoi/anny``."""
    return str(cache_root() / "anny")


class BodyConfig(StrictConfig):
    """Which SMPL-22 body model backs FK/skinning.

    ``anny`` (open default, Apache-2.0 code + CC0 data, rig ``game_engine``) needs no user files;
    ``smplx`` loads official SMPL-H / SMPL-X model files the user supplies.
    """

    backend: Literal["anny", "smplx"] = Field(
        "anny", description="Body model backend: 'anny' (open, default) or 'smplx' (official files)."
    )
    # --- smplx backend
    smplx_model_path: str | None = Field(
        None,
        description="Folder holding the official model files (e.g. <path>/smplh/SMPLH_NEUTRAL.pkl) or a "
        "model file itself; required when backend='smplx'.",
    )
    smplx_model_type: Literal["smplh", "smplx"] = Field("smplh", description="Official model family.")
    smplx_gender: Literal["neutral", "male", "female"] = Field("neutral", description="Model gender file.")
    smplx_num_betas: int = Field(
        16,
        ge=1,
        le=300,
        description="Shape coefficients (betas) used; smplx caps it at 10 when the file has fewer than 300 shape directions.",
    )
    # --- anny backend
    anny_rig: Literal["game_engine"] = Field(
        "game_engine",
        description="anny rig; only 'game_engine' holds all 22 SMPL joints without non-commercial files.",
    )
    anny_phenotypes: tuple[str, ...] = Field(
        ("gender", "age", "muscle", "weight", "height", "proportions"),
        description="anny phenotype parameters exposed as betas, in this order; each in [0, 1], 0.5 = average. "
        "Betas are offsets from 0.5 (beta=0 is the average body).",
    )
    anny_tpose_arm_drop_deg: float = Field(
        0.0,
        ge=-45.0,
        le=45.0,
        description="Arm angle below horizontal (degrees) of the rest pose that identity local rotations mean; "
        "0 = SMPL T-pose.",
    )
    cache_dir: str = location_field(
        default_factory=default_anny_cache_dir,
        description="Folder for the anny build cache (~0.8 GB); exported as ANNY_CACHE_DIR before anny builds.",
    )
    dtype: Literal["float32", "float64"] = Field("float32", description="Torch dtype of the model buffers.")

    @field_validator("anny_phenotypes")
    @classmethod
    def _check_phenotypes(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        allowed = {
            "gender",
            "age",
            "muscle",
            "weight",
            "height",
            "proportions",
            "cupsize",
            "firmness",
            "african",
            "asian",
            "caucasian",
        }
        bad = [v for v in value if v not in allowed]
        if bad or len(set(value)) != len(value) or not value:
            raise ValueError(
                f"body.anny_phenotypes: {list(value)} must be a non-empty list of distinct names from {sorted(allowed)}"
            )
        return value

    @model_validator(mode="after")
    def _check_smplx_path(self) -> BodyConfig:
        if self.backend == "smplx" and not self.smplx_model_path:
            raise ValueError(
                "body.smplx_model_path is required when body.backend='smplx': point it at the folder with the "
                "official SMPL-H/SMPL-X files (they cannot be shipped), or use backend='anny'."
            )
        return self
