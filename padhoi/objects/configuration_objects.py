"""Config of the `objects` stage: procedural families, held-out (unseen) declarations, BPS, real meshes.

All lengths are metres, masses kilograms, densities kg/m^3. A range is a pair ``[low, high]``
sampled uniformly (``low == high`` pins the value).
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from padhoi.configuration_base import StrictConfig

FamilyName = Literal["box", "table", "chair", "platform"]
Split = Literal["seen", "unseen"]
Range = tuple[float, float]


def _check_range(value: Range, field_name: str, minimum: float = 0.0, maximum: float | None = None) -> Range:
    low, high = float(value[0]), float(value[1])
    if low > high:
        raise ValueError(f"{field_name}: low {low} > high {high}; write it as [low, high]")
    if low < minimum:
        raise ValueError(f"{field_name}: low {low} is below the minimum {minimum}; raise it")
    if maximum is not None and high > maximum:
        raise ValueError(f"{field_name}: high {high} exceeds the maximum {maximum}; lower it")
    return (low, high)


class _FamilyConfig(StrictConfig):
    """Shared fields of every procedural family. Subclasses list their sampled ranges."""

    section: ClassVar[str] = "family"
    count: int = Field(10, ge=0, description="number of objects of this family")
    density_kg_m3: Range = Field(
        (300.0, 700.0), description="solid density range, kg/m^3 (mass = volume x density)"
    )
    friction: Range = Field((0.6, 1.0), description="sliding friction coefficient range (dimensionless)")

    @model_validator(mode="after")
    def _validate_ranges(self) -> _FamilyConfig:
        family = type(self).section
        for name, info in type(self).model_fields.items():
            value = getattr(self, name)
            if isinstance(value, tuple) and len(value) == 2 and info.annotation == Range:
                minimum = 0.0
                maximum = None
                if name.endswith("_m"):
                    minimum, maximum = (0.0 if "inset" in name else 1e-3), 10.0
                if name == "friction":
                    maximum = 5.0
                _check_range(value, f"objects.{family}.{name}", minimum, maximum)
        return self

    @classmethod
    def sampled_params(cls) -> tuple[str, ...]:
        """Names of the per-object params drawn from this family's ranges (see ``families.py``)."""
        return tuple(
            name
            for name, info in cls.model_fields.items()
            if info.annotation == Range and name not in ("friction",)
        )


class BoxFamilyConfig(_FamilyConfig):
    """Carry boxes (paper: edge U[0.3, 0.4] m)."""

    section: ClassVar[str] = "boxes"

    count: int = Field(32, ge=0, description="number of carry boxes")
    edge_m: Range = Field(
        (0.3, 0.4), description="edge length range, m; each of the 3 edges drawn independently"
    )
    cube: bool = Field(False, description="true: one edge length for all three axes (cubes)")
    density_kg_m3: Range = Field((40.0, 120.0), description="density range, kg/m^3 (0.35 m box: ~1.7-5 kg)")

    @classmethod
    def sampled_params(cls) -> tuple[str, ...]:
        return ("size_x_m", "size_y_m", "size_z_m", "density_kg_m3")


class TableFamilyConfig(_FamilyConfig):
    """Tables: one top slab on four legs. The top surface is at ``height_m``."""

    section: ClassVar[str] = "tables"

    count: int = Field(10, ge=0, description="number of tables")
    top_length_m: Range = Field((0.8, 1.6), description="table top size along X, m")
    top_width_m: Range = Field((0.5, 0.9), description="table top size along Y, m")
    top_thickness_m: Range = Field((0.02, 0.05), description="table top thickness, m")
    height_m: Range = Field((0.4, 0.8), description="height of the top surface above the floor, m")
    leg_width_m: Range = Field((0.03, 0.07), description="square leg cross-section edge, m")
    leg_inset_m: Range = Field((0.0, 0.08), description="leg inset from the top's corners, m")


class ChairFamilyConfig(_FamilyConfig):
    """Chairs: seat on four legs, back at -X (a seated person faces +X), optional armrests."""

    section: ClassVar[str] = "chairs"

    count: int = Field(20, ge=0, description="number of chairs")
    seat_depth_m: Range = Field((0.40, 0.55), description="seat size along X (front-back), m")
    seat_width_m: Range = Field((0.40, 0.55), description="seat size along Y (left-right), m")
    seat_thickness_m: Range = Field((0.03, 0.06), description="seat slab thickness, m")
    seat_height_m: Range = Field(
        (0.40, 0.55), description="height of the seat's top surface above the floor, m"
    )
    back_height_m: Range = Field((0.30, 0.55), description="backrest height above the seat surface, m")
    back_thickness_m: Range = Field((0.03, 0.06), description="backrest thickness along X, m")
    leg_width_m: Range = Field((0.03, 0.05), description="square leg cross-section edge, m")
    armrest_probability: float = Field(
        0.3, ge=0.0, le=1.0, description="probability that a chair has armrests"
    )
    armrest_height_m: Range = Field((0.18, 0.28), description="armrest bar top above the seat surface, m")
    armrest_width_m: Range = Field(
        (0.04, 0.08), description="armrest bar width along Y (also bar and post thickness), m"
    )

    @model_validator(mode="after")
    def _armrest_fits(self) -> ChairFamilyConfig:
        if self.armrest_height_m[1] >= self.back_height_m[0]:
            raise ValueError(
                "objects.chairs.armrest_height_m: high must stay below back_height_m low so armrests meet the back; "
                f"got {self.armrest_height_m[1]} >= {self.back_height_m[0]}"
            )
        if 2 * self.armrest_width_m[1] >= self.seat_width_m[0]:
            raise ValueError(
                "objects.chairs.armrest_width_m: two armrests must fit on the narrowest seat; lower it"
            )
        return self

    @classmethod
    def sampled_params(cls) -> tuple[str, ...]:
        return super().sampled_params() + ("has_armrests",)


class PlatformFamilyConfig(_FamilyConfig):
    """Climbing platforms: one solid block."""

    section: ClassVar[str] = "platforms"

    count: int = Field(10, ge=0, description="number of platforms")
    length_m: Range = Field((0.6, 1.5), description="platform size along X, m")
    width_m: Range = Field((0.6, 1.5), description="platform size along Y, m")
    height_m: Range = Field((0.2, 0.5), description="platform height (the step to climb), m")
    density_kg_m3: Range = Field((300.0, 800.0), description="density range, kg/m^3")


FAMILY_CONFIGS: dict[str, type[_FamilyConfig]] = {
    "box": BoxFamilyConfig,
    "table": TableFamilyConfig,
    "chair": ChairFamilyConfig,
    "platform": PlatformFamilyConfig,
}


class HeldOutRange(StrictConfig):
    """Objects of ``family`` whose param ``param`` lies in ``[low, high]`` are split "unseen"."""

    family: FamilyName = Field(description="procedural family the range applies to")
    param: str = Field(
        description="a sampled param of that family (e.g. 'seat_height_m', 'size_x_m', 'has_armrests')"
    )
    low: float = Field(description="inclusive lower bound, in the param's unit")
    high: float = Field(description="inclusive upper bound, in the param's unit")

    @model_validator(mode="after")
    def _valid(self) -> HeldOutRange:
        known = FAMILY_CONFIGS[self.family].sampled_params()
        if self.param not in known:
            raise ValueError(
                f"objects.unseen.ranges.param: {self.param!r} is not a param of {self.family}; use one of {known}"
            )
        if self.low > self.high:
            raise ValueError(
                f"objects.unseen.ranges ({self.family}.{self.param}): low {self.low} > high {self.high}"
            )
        return self


class UnseenConfig(StrictConfig):
    """Held-out declarations. An object is "unseen" iff its family is listed or any range matches."""

    families: tuple[FamilyName, ...] = Field((), description="procedural families held out entirely")
    ranges: tuple[HeldOutRange, ...] = Field(
        (
            HeldOutRange(family="chair", param="seat_height_m", low=0.52, high=0.55),
            HeldOutRange(family="table", param="top_length_m", low=1.45, high=1.6),
            HeldOutRange(family="box", param="size_z_m", low=0.385, high=0.4),
        ),
        description="held-out parameter sub-ranges",
    )


class RealMeshConfig(StrictConfig):
    """A real mesh to import (OBJ/PLY/GLB/STL via trimesh)."""

    path: Path = Field(description="mesh file path (absolute, or relative to the working directory)")
    object_id: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", description="unique id (letters, digits, _ and -)")
    family: str = Field(min_length=1, description="free family label, e.g. 'box', 'chair', 'largebox'")
    split: Split = Field("seen", description="'seen' or 'unseen'")
    scale: float = Field(1.0, gt=0.0, description="multiplier to metres (0.001 for a millimetre mesh)")
    density_kg_m3: float = Field(
        100.0, gt=0.0, description="density for the mass, kg/m^3 (ignored if mass_kg is set)"
    )
    mass_kg: float | None = Field(None, gt=0.0, description="explicit mass, kg; overrides volume x density")
    friction: float = Field(0.8, gt=0.0, description="sliding friction coefficient")


class ObjectsConfig(StrictConfig):
    """The `objects` stage section."""

    seed: int = Field(
        0, ge=0, description="master seed; object i of a family depends only on (seed, family, i)"
    )
    boxes: BoxFamilyConfig = Field(default_factory=BoxFamilyConfig, description="carry boxes")
    tables: TableFamilyConfig = Field(default_factory=TableFamilyConfig, description="tables")
    chairs: ChairFamilyConfig = Field(default_factory=ChairFamilyConfig, description="chairs")
    platforms: PlatformFamilyConfig = Field(
        default_factory=PlatformFamilyConfig, description="climbing platforms"
    )
    unseen: UnseenConfig = Field(default_factory=UnseenConfig, description="held-out families / param ranges")
    bps_points: int = Field(1024, ge=8, description="number of BPS basis points")
    bps_radius: float = Field(1.0, gt=0.0, description="radius of the ball holding the BPS basis, m")
    bps_seed: int = Field(0, ge=0, description="seed of the BPS basis")
    bps_surface_samples: int = Field(
        20000, ge=256, description="surface samples per object for the BPS nearest-point search"
    )
    sdf_grid_resolution: int = Field(
        64, ge=8, le=256, description="grid points per axis of imported meshes' SDF grid"
    )
    sdf_grid_padding_m: float = Field(
        0.05, ge=0.0, description="padding of the SDF grid around the mesh bounds, m"
    )
    real_meshes: tuple[RealMeshConfig, ...] = Field((), description="real meshes to import")
    include_omomo_largebox: bool = Field(
        True,
        description="import models/largebox/largebox.obj from the installed holosoma_retargeting package",
    )
    omomo_largebox_split: Split = Field(
        "seen", description="split of the OMOMO large box (OMOMO trains on it)"
    )

    @field_validator("real_meshes")
    @classmethod
    def _unique_ids(cls, value: tuple[RealMeshConfig, ...]) -> tuple[RealMeshConfig, ...]:
        ids = [m.object_id for m in value]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(
                f"objects.real_meshes: duplicate object_id {duplicates}; give each mesh its own id"
            )
        return value

    @model_validator(mode="after")
    def _held_out_ranges_reachable(self) -> ObjectsConfig:
        for rng in self.unseen.ranges:
            fam = self.family_config(rng.family)
            if rng.param == "has_armrests":
                continue
            if rng.family == "box" and rng.param.startswith("size_"):
                low, high = fam.edge_m  # type: ignore[attr-defined]
            else:
                low, high = getattr(fam, rng.param)
            if rng.high < low or rng.low > high:
                raise ValueError(
                    f"objects.unseen.ranges: {rng.family}.{rng.param} in [{rng.low}, {rng.high}] does not overlap "
                    f"its sampling range [{low}, {high}]; no object would be unseen - move it inside"
                )
        if self.include_omomo_largebox and any(m.object_id == "omomo_largebox" for m in self.real_meshes):
            raise ValueError(
                "objects.real_meshes: object_id 'omomo_largebox' is reserved by include_omomo_largebox"
            )
        return self

    def family_config(self, family: str) -> _FamilyConfig:
        """The family's config by family name ('box', 'table', 'chair', 'platform')."""
        return {"box": self.boxes, "table": self.tables, "chair": self.chairs, "platform": self.platforms}[
            family
        ]
