"""Multi-object long-horizon plans (the paper's long multi-stage figure: box → platform → chair).

A plan is a list of segments, each with its own object (so its own BPS), text and frames. An object is
placed in the world at its first waypoint (``yaw_deg`` about +Z) and rests there until its segment; during
its segment it follows its waypoints (one waypoint = it stays put: a platform to climb, a chair to sit on);
after it, it stays where the segment left it. Segment 0 starts from the model's training start state next to
its object (``padhoi.diffusion.cli.start_state``); segment ``k > 0`` continues the previous segment: its first
window is given the last ``overlap`` frames of segment ``k − 1`` (human channels unchanged, object channels
the new object at rest, hand-contact labels off) as a lead-in, exactly as a later window is given its
overlap (``generate_long_horizon_batch(lead_in=...)``), so the human pose is continuous across segments.

Frames (world, Z-up, metres, 30 fps): the stitched sequence has ``sum(segment.frames)`` frames; segment k's
generated frames are ``[offset_k, offset_k + frames_k)``. Seams: every window seam, segment seams included
(a segment seam is the transition from its lead-in's last frame to its first generated frame), measured on
the stitched sequence by ``seam_statistics``.

The plan file is TOML (read with ``tomllib``: data only, nothing runs)::

    [[segments]]
    object = "box_003"
    text = "A person approaches a box, picks it up, and places it in the designated location."
    frames = 240
    waypoints = [[1.0, 0.0], [2.0, 0.5], [2.6, 1.2]]

    [[segments]]
    object = "platform_002"
    text = "A person climbs onto a platform."
    frames = 150
    waypoints = [[3.6, 1.8]]
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field, ValidationError, field_validator

from padhoi.configuration_base import StrictConfig
from padhoi.dataset.features import CONTACTS, FEATURE_DIM, OBJ_ROT, OBJ_TRANS, OBJ_XY
from padhoi.diffusion.long_horizon import (
    LongHorizonPlan,
    condition_errors,
    generate_long_horizon_batch,
    seam_statistics,
)
from padhoi.diffusion.sampling import HOISampler
from padhoi.geometry.rotations import yaw_matrix

MAX_COORD_M = 1000.0  # metres: an object placement beyond this is a typo, not a room


class SegmentSpec(StrictConfig):
    """One segment of a plan file (world frame, metres)."""

    object: str = Field(min_length=1, description="object id of the objects artifact, or a mesh path")
    text: str = Field(
        min_length=1, description="prompt; several separated by '|' are spread over the segment"
    )
    frames: int = Field(gt=1, le=10_000, description="generated frames of this segment (30 fps)")
    waypoints: list[tuple[float, float]] = Field(
        min_length=1,
        description="object xy path [m, world]: first = where the object rests until its segment; one point = "
        "the object stays there (sit, climb)",
    )
    yaw_deg: float = Field(0.0, description="object heading about +Z [deg] while it rests")

    @field_validator("waypoints")
    @classmethod
    def _finite(cls, v: list[tuple[float, float]]) -> list[tuple[float, float]]:
        arr = np.asarray(v, np.float64)
        if not np.isfinite(arr).all() or np.abs(arr).max() > MAX_COORD_M:
            raise ValueError(f"every coordinate must be a finite number within ±{MAX_COORD_M:g} m")
        return v

    def prompts(self) -> list[str]:
        return [t.strip() for t in self.text.split("|") if t.strip()]


class PlanSpec(StrictConfig):
    """A plan file: ``[[segments]]`` tables, in order."""

    segments: list[SegmentSpec] = Field(min_length=1, max_length=64)

    @property
    def frames(self) -> int:
        return sum(s.frames for s in self.segments)


def load_plan(path: str | Path) -> PlanSpec:
    """Read and validate a TOML plan file; a bad file raises ``ValueError`` with one line naming the field."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"plan file {path} not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"plan file {path}: not valid TOML ({exc})") from None
    try:
        return PlanSpec.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        raise ValueError(
            f"plan file {path}: {where}: {err['msg']} (see padhoi/diffusion/plan.py for the format)"
        ) from None


@dataclass
class PlacedObject:
    """A plan segment's object as the generator needs it."""

    object_id: str
    bps: np.ndarray  # (N_bps, 3) BPS deltas [m]
    extents: np.ndarray  # (3,) object-frame AABB size [m]
    resting_height: float  # object-frame origin height [m] when resting upright


@dataclass
class PlanResult:
    """One stitched sample of a plan."""

    features: np.ndarray  # (N, D) world features; object channels = the segment's own object
    segment_offsets: list[int]  # first generated frame of each segment
    window_starts: list[int]  # every window's start frame (a segment's first window starts at its lead-in)
    overlap: int
    objects_trans: np.ndarray  # (M, N, 3) every segment object's position per frame [m]
    objects_rot: np.ndarray  # (M, N, 3, 3) every segment object's rotation per frame
    segment_index: np.ndarray  # (N,) int: the segment each frame belongs to
    texts: list[str]  # prompt of each window, in order
    seams: dict[str, Any]  # seam_statistics of the whole sequence (every window and segment seam)
    segment_seam_jumps: list[float]  # joint jump [m] at each segment seam (segments 1..M-1)
    raw_seam_max: float  # max joint jump [m] at any seam before the seam blend
    segment_figures: list[dict[str, Any]]  # per segment: frames, object, windows, condition errors


def object_rest_state(seg: SegmentSpec, obj: PlacedObject) -> tuple[np.ndarray, np.ndarray]:
    """``(xyz (3,), rotation (3, 3))`` of a segment's object resting at its first waypoint, turned ``yaw_deg``."""
    x, y = seg.waypoints[0]
    return np.array([x, y, obj.resting_height]), yaw_matrix(np.asarray(np.deg2rad(seg.yaw_deg)))


def segment_lead_in(previous: np.ndarray, overlap: int, seg: SegmentSpec, obj: PlacedObject) -> np.ndarray:
    """Lead-in ``(samples, overlap, D)`` of a segment from the previous segment's frames ``(samples, n, D)``:
    its last ``overlap`` frames, the object channels replaced by ``obj`` at rest and hand contacts cleared."""
    lead = np.array(previous[:, -overlap:], np.float32, copy=True)
    xyz, rot = object_rest_state(seg, obj)
    lead[..., OBJ_TRANS] = xyz
    lead[..., OBJ_ROT] = rot.reshape(-1)
    if lead.shape[-1] > FEATURE_DIM:
        lead[..., CONTACTS.start : CONTACTS.start + 2] = (
            0.0  # hands [left, right]: the new object is not held
        )
    return lead


def segment_plan(
    seg: SegmentSpec, obj: PlacedObject, start_frame: np.ndarray, frames: int, final_z: float
) -> LongHorizonPlan:
    """The ``LongHorizonPlan`` of one segment (``frames`` includes its lead-in): waypoints spread evenly over the
    frames (first = the start, last = the final object position at ``final_z``)."""
    wps = np.asarray(seg.waypoints, np.float32)
    k = len(wps)
    inner = k > 2
    return LongHorizonPlan(
        frames=frames,
        start_frame=np.asarray(start_frame, np.float32),
        waypoint_frames=np.round(np.linspace(0, frames - 1, k)).astype(int)[1:-1]
        if inner
        else np.zeros(0, int),
        waypoint_xy=wps[1:-1] if inner else np.zeros((0, 2), np.float32),
        final_object_xyz=np.array([wps[-1, 0], wps[-1, 1], final_z], np.float32),
        texts=seg.prompts(),
        bps=obj.bps,
        static_object=k == 1,
    )


def generate_plan(
    sampler: HOISampler,
    text_embed: Callable[[list[str]], np.ndarray],
    spec: PlanSpec,
    objects: list[PlacedObject],
    first_start: np.ndarray,
    samples: int = 1,
    overlap: int = 10,
    seed: int = 0,
    **sampling: Any,
) -> list[PlanResult]:
    """Generate every segment in order (module docstring) → one ``PlanResult`` per sample.

    ``objects[k]``: segment k's object; ``first_start (D,)``: world features of frame 0 (segment 0's start state,
    its object at its first waypoint). ``sampling``: ``generate_long_horizon_batch`` keywords (method, steps, eta,
    progress, blend_frames, condition_window_end, boundaries, inpaint, bf16). One segment gives exactly what
    ``generate_long_horizon_batch`` gives for its plan.
    """
    if len(objects) != len(spec.segments):
        raise ValueError(
            f"objects must give one object per segment ({len(spec.segments)}); got {len(objects)}"
        )
    n = spec.frames
    rest = [object_rest_state(s, o) for s, o in zip(spec.segments, objects, strict=True)]
    d = sampler.cfg.feature_dim
    out = np.zeros((samples, n, d), np.float32)
    obj_t = np.stack([np.broadcast_to(xyz, (samples, n, 3)) for xyz, _ in rest], 1).astype(np.float32)
    obj_r = np.stack([np.broadcast_to(r, (samples, n, 3, 3)) for _, r in rest], 1).astype(np.float32)
    seg_index = np.zeros(n, int)
    offsets: list[int] = []
    starts_all: list[int] = []
    texts: list[str] = []
    figures: list[list[dict[str, Any]]] = [[] for _ in range(samples)]
    raw = [0.0] * samples
    offset = 0
    for k, (seg, obj) in enumerate(zip(spec.segments, objects, strict=True)):
        final_z = (
            float(rest[k][0][2]) if k else float(first_start[OBJ_TRANS][2])
        )  # ends resting as it started
        if k == 0:
            lead, local0 = None, 0
            plan = segment_plan(seg, obj, first_start, seg.frames, final_z)
        else:
            lead = segment_lead_in(out[:, :offset], overlap, seg, obj)
            local0 = overlap
            plan = segment_plan(seg, obj, lead[0, 0], overlap + seg.frames, final_z)
        results = generate_long_horizon_batch(
            sampler, text_embed, plan, samples, overlap, seed=seed + 1000 * k, lead_in=lead, **sampling
        )
        first = offset - local0  # global frame of the segment's local frame 0
        starts_all += [first + s for s in results[0].starts]
        texts += results[0].texts
        for i, res in enumerate(results):
            seg_frames = res.features[local0:]
            out[i, offset : offset + seg.frames] = seg_frames
            obj_t[i, k, offset : offset + seg.frames] = seg_frames[:, OBJ_TRANS]
            obj_r[i, k, offset : offset + seg.frames] = seg_frames[:, OBJ_ROT].reshape(-1, 3, 3)
            obj_t[i, k, offset + seg.frames :] = seg_frames[-1, OBJ_TRANS]  # it stays where it was left
            obj_r[i, k, offset + seg.frames :] = seg_frames[-1, OBJ_ROT].reshape(3, 3)
            raw[i] = max(raw[i], res.raw_boundary_jump)
            figures[i].append(
                {
                    "segment": k,
                    "object": obj.object_id,
                    "texts": seg.prompts(),
                    "frames": [offset, offset + seg.frames],
                    "windows": len(res.starts),
                    "object_start_xy_m": [float(v) for v in plan.start_frame[OBJ_XY]],
                    **condition_errors(res.features[:, OBJ_TRANS], plan),
                }
            )
        seg_index[offset : offset + seg.frames] = k
        offsets.append(offset)
        offset += seg.frames
    blend = int(sampling.get("blend_frames", 0))
    outs = []
    for i in range(samples):
        st = seam_statistics(out[i], starts_all, overlap, blend)
        seg_jumps = [float(st["jumps"][o - 1]) for o in offsets[1:]]
        outs.append(
            PlanResult(
                features=out[i],
                segment_offsets=list(offsets),
                window_starts=list(starts_all),
                overlap=overlap,
                objects_trans=obj_t[i],
                objects_rot=obj_r[i],
                segment_index=seg_index.copy(),
                texts=list(texts),
                seams=st,
                segment_seam_jumps=seg_jumps,
                segment_figures=figures[i],
                raw_seam_max=raw[i],
            )
        )
    return outs
