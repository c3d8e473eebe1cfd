"""Config of the ``motions`` stage: which motion sources to resolve into records."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from padhoi.configuration_base import StrictConfig

SourceKind = Literal["deepmimic", "omomo", "omomo_demo", "climb_demo", "amass"]


class MotionSourceConfig(StrictConfig):
    """One motion source. ``kind`` picks the loader (``padhoi.motion.loaders.LOADERS``); ``path``
    defaults to the installed data for deepmimic / omomo_demo / climb_demo and is required for
    omomo / amass. ``clips`` (exact clip names) or ``glob`` (shell pattern on clip names) select clips."""

    name: str = Field(..., min_length=1, description="Source name (prefix of record names: '<name>/<clip>').")
    kind: SourceKind = Field(..., description="Loader: deepmimic | omomo | omomo_demo | climb_demo | amass.")
    path: str | None = Field(
        None, description="File or folder of the data; None = the installed default (if any)."
    )
    clips: tuple[str, ...] | None = Field(
        None, description="Clip names to load (None = all, or those matching glob)."
    )
    glob: str | None = Field(None, description="fnmatch pattern on clip names, e.g. 'walk*'.")
    text: str | None = Field(
        None, description="Text description for every record (None = the loader's default)."
    )
    task: str = Field("", description="Task label for the records ('carry', 'sit', 'climb' or '').")
    split: Literal["auto", "train", "test"] = Field(
        "auto",
        description="The source's own split (OMOMO's train_/test_ files, a declared held-out clip): 'test' records "
        "are only ever evaluated (the dataset's val split when their object is seen), 'train' records never are; "
        "'auto' lets the dataset draw its val fraction.",
    )
    max_frames: int | None = Field(
        None, ge=2, description="Truncate each clip to at most this many frames (30 fps)."
    )
    fps: float = Field(
        30.0, gt=0, description="Output frame rate (frames/s); every record is resampled to it."
    )

    @model_validator(mode="after")
    def _check(self) -> MotionSourceConfig:
        if self.kind in ("omomo", "amass") and not self.path:
            raise ValueError(
                f"motions.sources[{self.name}].path is required for kind={self.kind!r} (the user's downloaded data); "
                "set it to the joblib file / AMASS folder"
            )
        if self.clips is not None and self.glob is not None:
            raise ValueError(f"motions.sources[{self.name}]: give clips or glob, not both")
        return self


def _default_sources() -> tuple[MotionSourceConfig, ...]:
    return (
        MotionSourceConfig(name="deepmimic", kind="deepmimic"),
        MotionSourceConfig(name="omomo_demo", kind="omomo_demo", task="carry"),
    )


class MotionsConfig(StrictConfig):
    """The ``motions`` stage: resolve every source into 30 fps Z-up ``MotionRecord`` files."""

    sources: tuple[MotionSourceConfig, ...] = Field(
        default_factory=_default_sources, description="Motion sources, loaded in order."
    )
    compute_joints: bool = Field(
        True, description="Fill missing SMPL-22 joints (T, 24, 3) by FK with the shared body model."
    )
    min_frames: int = Field(2, ge=1, description="Drop records shorter than this many frames.")

    @field_validator("sources")
    @classmethod
    def _unique(cls, v: tuple[MotionSourceConfig, ...]) -> tuple[MotionSourceConfig, ...]:
        names = [s.name for s in v]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"motions.sources: duplicate source names {dup}; give each source a unique name")
        if not v:
            raise ValueError(
                "motions.sources: empty; add at least one source (e.g. {name='deepmimic', kind='deepmimic'})"
            )
        return v
