"""Procedural object families: seeded params -> axis-aligned box primitives.

Primitives are first laid out in a *floor frame* (floor at z = 0, footprint centred on the z axis)
and then shifted so the object frame's origin is the centre of the axis-aligned bounding box
(ARCHITECTURE.md "Objects artifact"). Chairs face +X: a seated person looks along +X, the back is
at -X. Object ``i`` of a family depends only on ``(seed, family, i)``, so growing a count keeps the
earlier objects identical.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from padhoi.objects.configuration_objects import (
    BoxFamilyConfig,
    ChairFamilyConfig,
    ObjectsConfig,
    PlatformFamilyConfig,
    TableFamilyConfig,
)
from padhoi.objects.primitives import BoxPrimitive

FAMILY_CODES = {"box": 1, "table": 2, "chair": 3, "platform": 4}


@dataclass(frozen=True)
class ProceduralSpec:
    """One sampled procedural object before meshing (primitives in the object frame)."""

    object_id: str
    family: str
    params: dict[str, Any]
    primitives: tuple[BoxPrimitive, ...]
    density_kg_m3: float
    friction: float


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1])) if bounds[1] > bounds[0] else float(bounds[0])


def _box(lower: list[float], upper: list[float]) -> BoxPrimitive:
    return BoxPrimitive.from_bounds(lower, upper)


def _box_params(cfg: BoxFamilyConfig, rng: np.random.Generator) -> tuple[dict, list[BoxPrimitive]]:
    if cfg.cube:
        edge = _uniform(rng, cfg.edge_m)
        sx = sy = sz = edge
    else:
        sx, sy, sz = (_uniform(rng, cfg.edge_m) for _ in range(3))
    params = {"size_x_m": sx, "size_y_m": sy, "size_z_m": sz}
    return params, [_box([-sx / 2, -sy / 2, 0.0], [sx / 2, sy / 2, sz])]


def _table_params(cfg: TableFamilyConfig, rng: np.random.Generator) -> tuple[dict, list[BoxPrimitive]]:
    length, width = _uniform(rng, cfg.top_length_m), _uniform(rng, cfg.top_width_m)
    thickness, height = _uniform(rng, cfg.top_thickness_m), _uniform(rng, cfg.height_m)
    leg = _uniform(rng, cfg.leg_width_m)
    inset = _uniform(rng, cfg.leg_inset_m)
    thickness = min(thickness, 0.5 * height)
    inset = min(inset, 0.5 * width - leg - 1e-3, 0.5 * length - leg - 1e-3)
    inset = max(inset, 0.0)
    params = {
        "top_length_m": length,
        "top_width_m": width,
        "top_thickness_m": thickness,
        "height_m": height,
        "leg_width_m": leg,
        "leg_inset_m": inset,
    }
    under = height - thickness
    boxes = [_box([-length / 2, -width / 2, under], [length / 2, width / 2, height])]
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            x_out, y_out = sx * (length / 2 - inset), sy * (width / 2 - inset)
            x_in, y_in = x_out - sx * leg, y_out - sy * leg
            boxes.append(
                _box([min(x_out, x_in), min(y_out, y_in), 0.0], [max(x_out, x_in), max(y_out, y_in), under])
            )
    return params, boxes


def _chair_params(cfg: ChairFamilyConfig, rng: np.random.Generator) -> tuple[dict, list[BoxPrimitive]]:
    depth, width = _uniform(rng, cfg.seat_depth_m), _uniform(rng, cfg.seat_width_m)
    thickness, seat_h = _uniform(rng, cfg.seat_thickness_m), _uniform(rng, cfg.seat_height_m)
    back_h, back_t = _uniform(rng, cfg.back_height_m), _uniform(rng, cfg.back_thickness_m)
    leg = _uniform(rng, cfg.leg_width_m)
    has_arms = bool(rng.uniform() < cfg.armrest_probability)
    arm_h, arm_w = _uniform(rng, cfg.armrest_height_m), _uniform(rng, cfg.armrest_width_m)
    thickness = min(thickness, 0.5 * seat_h)
    back_t = min(back_t, 0.5 * depth)
    params: dict[str, Any] = {
        "seat_depth_m": depth,
        "seat_width_m": width,
        "seat_thickness_m": thickness,
        "seat_height_m": seat_h,
        "back_height_m": back_h,
        "back_thickness_m": back_t,
        "leg_width_m": leg,
        "has_armrests": has_arms,
    }
    under = seat_h - thickness
    x0, x1, y0, y1 = -depth / 2, depth / 2, -width / 2, width / 2
    boxes = [_box([x0, y0, under], [x1, y1, seat_h])]
    for xs in ((x0, x0 + leg), (x1 - leg, x1)):
        for ys in ((y0, y0 + leg), (y1 - leg, y1)):
            boxes.append(_box([xs[0], ys[0], 0.0], [xs[1], ys[1], under]))
    boxes.append(_box([x0, y0, seat_h], [x0 + back_t, y1, seat_h + back_h]))  # back at -X
    if has_arms:
        params["armrest_height_m"] = arm_h
        params["armrest_width_m"] = arm_w
        bar_t = min(arm_w, 0.5 * arm_h)
        for ys in ((y0, y0 + arm_w), (y1 - arm_w, y1)):
            boxes.append(
                _box([x0 + back_t, ys[0], seat_h + arm_h - bar_t], [x1, ys[1], seat_h + arm_h])
            )  # bar
            boxes.append(_box([x1 - arm_w, ys[0], seat_h], [x1, ys[1], seat_h + arm_h - bar_t]))  # front post
    return params, boxes


def _platform_params(cfg: PlatformFamilyConfig, rng: np.random.Generator) -> tuple[dict, list[BoxPrimitive]]:
    length, width, height = (
        _uniform(rng, cfg.length_m),
        _uniform(rng, cfg.width_m),
        _uniform(rng, cfg.height_m),
    )
    params = {"length_m": length, "width_m": width, "height_m": height}
    return params, [_box([-length / 2, -width / 2, 0.0], [length / 2, width / 2, height])]


_BUILDERS = {"box": _box_params, "table": _table_params, "chair": _chair_params, "platform": _platform_params}


def recentre(primitives: list[BoxPrimitive]) -> tuple[list[BoxPrimitive], np.ndarray]:
    """Shift primitives so the AABB centre is the origin; returns (primitives, the AABB centre (3,) before)."""
    corners = np.concatenate([p.corners() for p in primitives])
    centre = 0.5 * (corners.min(0) + corners.max(0))
    return [p.translated(-centre) for p in primitives], centre


def sample_procedural(family: str, index: int, config: ObjectsConfig) -> ProceduralSpec:
    """Sample object ``index`` of ``family`` ('box'|'table'|'chair'|'platform') deterministically."""
    if family not in _BUILDERS:
        raise ValueError(f"family {family!r} is not procedural; use one of {sorted(_BUILDERS)}")
    family_cfg = config.family_config(family)
    rng = np.random.default_rng([config.seed, FAMILY_CODES[family], index])
    density = _uniform(rng, family_cfg.density_kg_m3)
    friction = _uniform(rng, family_cfg.friction)
    params, boxes = _BUILDERS[family](family_cfg, rng)  # type: ignore[operator]
    params["density_kg_m3"] = density
    boxes, _ = recentre(boxes)
    return ProceduralSpec(f"{family}_{index:03d}", family, params, tuple(boxes), density, friction)


def is_unseen(family: str, params: dict[str, Any], config: ObjectsConfig) -> bool:
    """True iff the family is held out or a held-out range covers one of its params."""
    if family in config.unseen.families:
        return True
    for held in config.unseen.ranges:
        if held.family == family and held.param in params:
            value = float(params[held.param])
            if held.low <= value <= held.high:
                return True
    return False
