"""Long-horizon generation: overlapping windows, each sampled in its own canonical frame, with the
previous window's overlap frames injected as hard constraints, stitched in the world frame.

Plan (world frame, Z-up, metres, 30 fps): a start state (object pose + human pose at frame 0), object
xy waypoints at given frames (densified to a piecewise-linear path), the final object xyz, and text
segments spread evenly over the frames. With ``boundaries = "fixed"`` window ``k`` covers frames
``[k·(W−o), k·(W−o)+W)``; ``"avoid_conditions"`` (``sampling.window_boundaries``) starts a window
earlier where one of its overlap frames would be a frame the previous window conditions (``plan_window_starts``).
Its conditions (``window_conditions``) are the CHOIS mask (window frame 0 full state — for ``k > 0`` the ``o`` overlap frames —,
object xy of the densified path at window frames 29/59/89 and at its last frame — unless
``condition_window_end = "final_only"`` —, object xyz at the sequence's last frame) plus the user's waypoints at their
exact frames.

Seams: the injected overlap frames are kept bit-exact, so any jump sits at the transition from the
last injected frame to the first generated one and comes from the denoiser not continuing the overlap (the
bookkeeping itself reproduces a known trajectory exactly: ``tests/diffusion/test_long_horizon_seams.py``).
``blend_frames > 0`` then fades that jump out over the next frames (``blend_seam``, an extra on top of the
CHOIS scheme); the result reports both the raw and the blended seam figures.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from padhoi.dataset.features import (
    FEATURE_DIM,
    JOINTS,
    OBJ_XY,
    OBJ_XYZ,
    OBJECT,
    WAYPOINT_FRAMES,
    canonical_transform,
    decanonicalize,
    features_to_sequence,
    project_to_rotation,
    to_canonical,
)
from padhoi.diffusion.sampling import HOISampler
from padhoi.geometry.rotations import matrix_to_quat
from padhoi.motion.holosoma_loaders import smpl24_local_from_global


@dataclass
class LongHorizonPlan:
    """What to generate (all world frame)."""

    frames: int  # total frames N
    start_frame: np.ndarray  # (D,) world features of frame 0 (object state + human pose; contacts ignored)
    waypoint_frames: np.ndarray  # (K,) frame indices of object xy waypoints (increasing, first may be 0)
    waypoint_xy: np.ndarray  # (K, 2) metres
    final_object_xyz: np.ndarray  # (3,) metres, object position at frame N-1
    texts: list[str]  # one prompt per segment; segments split the frames evenly
    bps: np.ndarray  # (N_bps, 3) object BPS deltas [m]
    # the object does not move (a chair to sit on, a platform to climb): its start pose is a hard condition of
    # every frame, whatever ``inpaint`` says (it is known, not a target the model may miss)
    static_object: bool = False

    def validate(self, window: int) -> None:
        if self.frames < 2:
            raise ValueError(f"plan.frames must be >= 2; got {self.frames}")
        if self.start_frame.ndim != 1 or self.start_frame.shape[0] < FEATURE_DIM:
            raise ValueError(
                f"plan.start_frame must be (216,) or (220,) features; got {self.start_frame.shape}"
            )
        wf = np.asarray(self.waypoint_frames)
        if wf.ndim != 1 or np.any(np.diff(wf) <= 0) or (wf.size and (wf[0] < 0 or wf[-1] >= self.frames)):
            raise ValueError(
                f"plan.waypoint_frames must be increasing frame indices in [0, {self.frames - 1}]; got {wf}"
            )
        if np.asarray(self.waypoint_xy).shape != (wf.size, 2):
            raise ValueError(
                f"plan.waypoint_xy must be ({wf.size}, 2); got {np.asarray(self.waypoint_xy).shape}"
            )
        if not self.texts:
            raise ValueError("plan.texts needs at least one prompt")

    def object_xy_path(self) -> np.ndarray:
        """Dense ``(N, 2)`` object xy path: piecewise linear through start, waypoints and the final xyz."""
        frames = [0, *[int(f) for f in self.waypoint_frames if 0 < f < self.frames - 1], self.frames - 1]
        pts = [
            self.start_frame[OBJ_XY],
            *[
                xy
                for f, xy in zip(self.waypoint_frames, self.waypoint_xy, strict=False)
                if 0 < f < self.frames - 1
            ],
            self.final_object_xyz[:2],
        ]
        pts = np.asarray(pts, np.float64)
        t = np.arange(self.frames)
        return np.stack([np.interp(t, frames, pts[:, 0]), np.interp(t, frames, pts[:, 1])], -1)

    def text_at(self, frame: int) -> str:
        seg = min(int(frame * len(self.texts) / self.frames), len(self.texts) - 1)
        return self.texts[seg]


def window_starts(frames: int, window: int, overlap: int) -> list[int]:
    """Start frames of the windows covering ``frames`` with ``overlap`` shared frames."""
    if not 0 < overlap < window:
        raise ValueError(f"overlap must be in [1, window-1={window - 1}]; got {overlap}")
    stride = window - overlap
    starts = [0]
    while starts[-1] + window < frames:
        starts.append(starts[-1] + stride)
    return starts


def window_conditions(
    plan: LongHorizonPlan,
    path: np.ndarray,
    start: int,
    length: int,
    given: np.ndarray | None,
    window: int,
    dim: int,
    condition_window_end: str = "all",
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame ``known (window, dim)`` and ``mask (window, dim)`` bool of the window starting at ``start``.

    ``given``: the injected first frames ``(g, dim)`` (the start state for the first window, the previous window's
    overlap frames after it); ``path``: ``plan.object_xy_path()``. Conditioned after them: the path's object xy at
    window frames 29/59/89 (not the last frame), the user's waypoints at their exact frames, and the window's last
    frame — object xyz when it is the sequence's last frame; otherwise the path's xy when ``condition_window_end =
    "all"`` (CHOIS) and nothing when ``"final_only"`` (the next window carries the path on from its overlap).
    ``plan.static_object``: the start object pose (translation + rotation) at every frame after ``given``.
    """
    if condition_window_end not in ("all", "final_only"):
        raise ValueError(f"condition_window_end must be 'all' or 'final_only'; got {condition_window_end!r}")
    known = np.zeros((window, dim), np.float32)
    mask = np.zeros((window, dim), bool)
    g = 0 if given is None else len(given)
    if g:
        known[:g] = given
        mask[:g, :FEATURE_DIM] = True
    for f in WAYPOINT_FRAMES:
        if g <= f < length - 1:
            known[f, OBJ_XY] = path[start + f]
            mask[f, OBJ_XY] = True
    for f, xy in zip(
        plan.waypoint_frames, plan.waypoint_xy, strict=False
    ):  # user waypoints are hard constraints too
        if g <= f - start < length:
            known[f - start, OBJ_XY] = xy
            mask[f - start, OBJ_XY] = True
    if plan.static_object:
        known[g:length, OBJECT] = plan.start_frame[OBJECT]
        mask[g:length, OBJECT] = True
    last = length - 1
    if start + last == plan.frames - 1:
        known[last, OBJ_XYZ] = plan.final_object_xyz
        mask[last, OBJ_XYZ] = True
    elif condition_window_end == "all":
        known[last, OBJ_XY] = path[start + last]
        mask[last, OBJ_XY] = True
    return known, mask


def conditioned_frames(
    plan: LongHorizonPlan, start: int, length: int, given: int, condition_window_end: str = "all"
) -> list[int]:
    """Absolute frames (after the ``given`` injected ones) that ``window_conditions`` constrains in a window."""
    out = [start + f for f in WAYPOINT_FRAMES if given <= f < length - 1]
    out += [int(f) for f in plan.waypoint_frames if given <= f - start < length]
    if start + length - 1 == plan.frames - 1 or condition_window_end == "all":
        out.append(start + length - 1)
    return sorted(set(out))


def plan_window_starts(
    plan: LongHorizonPlan,
    window: int,
    overlap: int,
    boundaries: str = "fixed",
    condition_window_end: str = "all",
) -> list[int]:
    """Window start frames: ``"fixed"`` = ``window_starts`` (stride ``window − overlap``); ``"avoid_conditions"`` =
    each next window starts early enough that none of its ``overlap`` frames is a frame the previous window
    conditions (``conditioned_frames``), so no spiked, conditioned frame is handed on as overlap (may add a window);
    the final window starts at the earliest such frame from ``max(previous start + its given frames, frames − window)``.
    """
    if boundaries == "fixed":
        return window_starts(plan.frames, window, overlap)
    if boundaries != "avoid_conditions":
        raise ValueError(f"boundaries must be 'fixed' or 'avoid_conditions'; got {boundaries!r}")
    window_starts(plan.frames, window, overlap)  # validates the overlap
    n, stride = plan.frames, window - overlap
    starts = [0]
    while starts[-1] + window < n:
        s = starts[-1]
        cond = conditioned_frames(plan, s, window, overlap if s > 0 else 1, condition_window_end)
        nxt = s + stride
        while True:
            hit = [c for c in cond if nxt <= c < nxt + overlap]
            if not hit:
                break
            nxt = min(hit) - overlap
        g = overlap if s > 0 else 1
        if nxt <= s + g - 1:  # cannot avoid: keep the fixed stride
            nxt = s + stride
        if nxt + window >= n:  # the final window: start it as early as allowed so it is not a stub
            free = [
                c
                for c in range(max(s + g, n - window), nxt + 1)
                if not any(c <= f < c + overlap for f in cond)
            ]
            nxt = free[0] if free else nxt
        starts.append(nxt)
    return starts


@dataclass
class LongHorizonResult:
    features: np.ndarray  # (N, D) world features
    starts: list[int]
    overlap: int
    texts: list[str]  # prompt used per window
    boundary_jump: float = 0.0  # max joint displacement [m] between consecutive frames at window seams
    within_max: float = 0.0  # max joint displacement [m] between consecutive frames elsewhere
    per_frame_jump: np.ndarray = field(default_factory=lambda: np.zeros(0))
    within_median: float = 0.0  # median joint displacement [m] between consecutive frames away from seams
    raw_boundary_jump: float = (
        0.0  # boundary_jump before the seam blend (= boundary_jump when blend_frames = 0)
    )
    blend_frames: int = 0
    blend_zone_max: float = (
        0.0  # max joint displacement [m] over each seam and the blend_frames − 1 transitions after it
    )

    def seam_figures(self) -> dict[str, float | int]:
        """The issue-8 seam statistics (metres per frame at 30 fps; 'jump' = max over the 24 joints)."""
        return {
            "max_joint_jump_at_seams_m": self.boundary_jump,
            "max_joint_jump_within_windows_m": self.within_max,
            "median_joint_jump_within_windows_m": self.within_median,
            "max_joint_jump_at_seams_before_blend_m": self.raw_boundary_jump,
            "seam_blend_frames": self.blend_frames,
            "max_joint_jump_in_seam_blend_zones_m": self.blend_zone_max,
        }


def joint_jumps(features: np.ndarray) -> np.ndarray:
    """Per transition ``(N−1,)``: max over the 24 joints of ‖J_{t+1} − J_t‖ [m]."""
    j = features[:, JOINTS].reshape(len(features), -1, 3)
    return np.linalg.norm(j[1:] - j[:-1], axis=-1).max(-1)


def seam_transitions(starts: list[int], overlap: int, frames: int) -> list[int]:
    """Transition indices ``t`` (frame t → t+1) at the seams: last injected frame ``s + overlap − 1`` of each
    window after the first → its first generated frame."""
    return [s + overlap - 1 for s in starts[1:] if s + overlap < frames]


def seam_statistics(
    features: np.ndarray, starts: list[int], overlap: int, zone: int = 0, lead: int = 0
) -> dict[str, object]:
    """Joint-jump figures [m per frame] of stitched ``features (N, D)``: ``seam_max`` (the seam transitions —
    with a ``lead``-frame lead-in, also its last frame → the first generated one), ``within_max`` /
    ``within_median`` (every other transition), ``zone_max`` (the seam transition and the ``zone − 1`` after it,
    where a seam blend spreads the jump), ``jumps (N−1,)``."""
    jumps = joint_jumps(features)
    seams = seam_transitions(starts, overlap, len(features)) + ([lead - 1] if lead else [])
    seam = np.zeros(len(jumps), bool)
    seam[seams] = True
    in_zone = np.zeros(len(jumps), bool)
    for t in seams:
        in_zone[t : t + max(int(zone), 1)] = True
    rest = jumps[~seam]
    return {
        "seam_max": float(jumps[seam].max()) if seam.any() else 0.0,
        "within_max": float(rest.max()) if rest.size else 0.0,
        "within_median": float(np.median(rest)) if rest.size else 0.0,
        "zone_max": float(jumps[in_zone].max()) if in_zone.any() else 0.0,
        "jumps": jumps,
    }


def blend_seam(window: np.ndarray, given: int, frames: int) -> np.ndarray:
    """Fade out the jump after ``given`` injected frames of a (world-frame) window ``(L, D)`` over ``frames`` frames.

    The residual ``r = x[given] − (x[given−1] + v)`` (``v`` = last injected velocity, a constant-velocity
    continuation of the previous window) is subtracted from the generated frames with cosine weights
    ``c_i = ½(1 + cos(π i / frames))``, i = 0..frames−1: the first generated frame continues the previous
    window exactly and the correction is gone ``frames`` frames after the seam. Every channel is shifted
    alike (joints and object in metres, 6D/matrix entries are re-orthonormalised by their readers); the
    injected frames are untouched. ``frames = 0`` returns the window unchanged.
    """
    x = np.array(window, dtype=np.float64, copy=True)
    k = min(int(frames), len(x) - given)
    if k <= 0 or given < 1:
        return x.astype(window.dtype)
    if given >= 2:
        v = x[given - 1] - x[given - 2]
    elif given + 1 < len(x):
        v = x[given + 1] - x[given]
    else:
        v = np.zeros_like(x[0])
    r = x[given] - (x[given - 1] + v)
    c = 0.5 * (1.0 + np.cos(np.pi * np.arange(k) / max(int(frames), 1)))
    x[given : given + k] -= c[:, None] * r[None]
    return x.astype(window.dtype)


def condition_errors(obj_trans: np.ndarray, plan: LongHorizonPlan) -> dict[str, float]:
    """How far the generated object centre ``obj_trans (T, 3)`` (world, m) is from the plan's conditions: the start
    (3-d, frame 0), each user waypoint (xy at its frame; the max) and the final object position (3-d, last frame)."""
    start = float(np.linalg.norm(obj_trans[0] - plan.start_frame[OBJ_XYZ]))
    end = float(np.linalg.norm(obj_trans[-1] - plan.final_object_xyz))
    frames = np.asarray(plan.waypoint_frames, int)
    way = np.linalg.norm(obj_trans[frames, :2] - np.asarray(plan.waypoint_xy), axis=-1) if len(frames) else []
    return {
        "start_error_m": start,
        "waypoint_error_max_m": float(np.max(way)) if len(way) else 0.0,
        "end_error_m": end,
    }


def generate_long_horizon(
    sampler: HOISampler,
    text_embed,
    plan: LongHorizonPlan,
    overlap: int = 10,
    method: str = "ddim",
    steps: int = 50,
    eta: float = 0.0,
    seed: int = 0,
    progress: bool = False,
    blend_frames: int = 0,
    condition_window_end: str = "final_only",
    boundaries: str = "fixed",
    inpaint: bool = False,
) -> LongHorizonResult:
    """Generate ``plan.frames`` frames window by window (see module docstring): ``generate_long_horizon_batch``
    with one sample."""
    return generate_long_horizon_batch(
        sampler,
        text_embed,
        plan,
        1,
        overlap,
        method,
        steps,
        eta,
        seed,
        progress,
        blend_frames,
        condition_window_end,
        boundaries,
        inpaint,
    )[0]


def generate_long_horizon_batch(
    sampler: HOISampler,
    text_embed,
    plan: LongHorizonPlan,
    samples: int = 1,
    overlap: int = 10,
    method: str = "ddim",
    steps: int = 50,
    eta: float = 0.0,
    seed: int = 0,
    progress: bool = False,
    blend_frames: int = 0,
    condition_window_end: str = "final_only",
    boundaries: str = "fixed",
    inpaint: bool = False,
    lead_in: np.ndarray | None = None,
    bf16: bool = False,
) -> list[LongHorizonResult]:
    """``samples`` sequences of one plan, each window of all of them denoised in one batch (different noise; the
    first sample is the one ``samples = 1`` gives, up to batch round-off).

    The previous window's overlap frames are always inpainted (CHOIS's long-sequence scheme); the other
    conditions (start state, waypoints, final object position) are model inputs, hard-inpainted too only with
    ``inpaint`` (``HOISampler.sample``).

    ``text_embed(list[str]) -> (B, text_dim)`` (e.g. ``CachedTextEncoder.encode``). ``blend_frames``: frames
    after each seam over which the model's jump is faded out (``blend_seam``; 0 = off); the window's hard
    constraints after the overlap (object waypoints) are re-imposed after blending. ``condition_window_end``
    (``window_conditions``) and ``boundaries`` (``plan_window_starts``) place the conditions and the seams.

    ``lead_in (samples, g, D)`` (1 ≤ g < window; world features, ``g`` is normally the overlap): the sequence's
    first ``g`` frames are given — e.g. the end of a previous segment with the next object in place
    (``padhoi.diffusion.plan``) — and the first window continues them exactly as a later window continues its
    overlap (inpainted, kept bit-exact, seam-blended); ``plan.start_frame`` should be ``lead_in[0, 0]``.
    ``bf16``: the denoiser's forwards under bfloat16 autocast (``HOISampler.sample``).
    """
    if blend_frames < 0:
        raise ValueError(f"blend_frames must be >= 0; got {blend_frames}")
    if samples < 1:
        raise ValueError(f"samples must be >= 1; got {samples}")
    w = sampler.cfg.window
    d = sampler.cfg.feature_dim
    plan.validate(w)
    n = plan.frames
    path = plan.object_xy_path()
    starts = plan_window_starts(plan, w, overlap, boundaries, condition_window_end)
    out = np.zeros((samples, n, d), np.float32)
    raw_out = out.copy() if blend_frames else None
    start = np.zeros(d, np.float32)
    start[:FEATURE_DIM] = plan.start_frame[:FEATURE_DIM]
    lead = 0
    if lead_in is not None:
        lead_in = np.asarray(lead_in, np.float32)
        if lead_in.ndim != 3 or lead_in.shape[0] != samples or not 1 <= lead_in.shape[1] < min(w, n):
            raise ValueError(
                f"lead_in must be (samples={samples}, g, D) with 1 <= g < min(window={w}, frames={n}); "
                f"got {lead_in.shape}"
            )
        lead = lead_in.shape[1]
        out[:, :lead, : min(d, lead_in.shape[2])] = lead_in[..., :d]
        if raw_out is not None:
            raw_out[:, :lead] = out[:, :lead]
    used_texts = []
    for k, s in enumerate(starts):
        length = min(w, n - s)
        given = (
            overlap if k > 0 else lead
        )  # frames continued exactly (0: the first window from a start state)
        windows = [
            window_conditions(
                plan,
                path,
                s,
                length,
                out[i, s : s + given] if given else start[None],
                w,
                d,
                condition_window_end,
            )
            for i in range(samples)
        ]
        known = np.stack([kn for kn, _ in windows])
        mask = windows[0][1]  # the same conditions for every sample; only the overlap values differ
        canon = np.stack([canonical_transform(kn[:1].astype(np.float64)).astype(np.float32) for kn in known])
        known_c = np.stack([to_canonical(kn, c) for kn, c in zip(known, canon, strict=True)])
        text = plan.text_at(s + length // 2)
        used_texts.append(text)
        hard = mask.copy() if inpaint else np.zeros_like(mask)
        if given:
            hard[:given] = mask[:given]
        if plan.static_object:
            hard[:, OBJECT] = mask[:, OBJECT]
        batch = sampler.sample(
            known_c,
            np.repeat(mask[None], samples, 0),
            np.repeat(plan.bps[None], samples, 0),
            np.repeat(text_embed([text]), samples, 0),
            np.full(samples, length),
            method=method,
            steps=steps,
            eta=eta,
            seed=seed + k,
            progress=progress,
            inpaint=np.repeat(hard[None], samples, 0),
            bf16=bf16,
        )
        for i in range(samples):
            world = decanonicalize(batch[i], canon[i]).astype(np.float32)
            if given:  # the injected frames are the previous window's (or the lead-in): keep them bit-exact
                world[:given] = out[i, s : s + given]
            if raw_out is not None and given:
                raw_out[i, s + given : s + length] = world[given:length]
                blended = blend_seam(world[:length], given, blend_frames)
                world[:length] = np.where(
                    hard[:length], known[i, :length], blended
                )  # inpainted entries stay exact
            elif raw_out is not None:
                raw_out[i, s : s + length] = world[:length]
            out[i, s : s + length] = world[:length]
    results = []
    for i in range(samples):
        st = seam_statistics(out[i], starts, overlap, blend_frames, lead)
        raw_boundary = (
            seam_statistics(raw_out[i], starts, overlap, lead=lead)["seam_max"]
            if raw_out is not None
            else st["seam_max"]
        )
        results.append(
            LongHorizonResult(
                out[i],
                starts,
                overlap,
                list(used_texts),
                boundary_jump=st["seam_max"],
                within_max=st["within_max"],
                per_frame_jump=st["jumps"],
                within_median=st["within_median"],
                raw_boundary_jump=raw_boundary,
                blend_frames=int(blend_frames),
                blend_zone_max=st["zone_max"],
            )
        )
    return results


def features_to_smpl_params(features: np.ndarray, fps: float = 30.0) -> dict[str, np.ndarray]:
    """World features ``(N, D)`` → SMPL-22 parameters and object poses.

    Returns ``root_trans (N, 3)`` (the pelvis joint position, metres — an SMPL body model's root
    translation differs from it by the model's rest pelvis offset), ``root_rot (N, 4)`` wxyz,
    ``local_rot (N, 21, 4)`` wxyz (joint j relative to its parent: ``R_parent(j)ᵀ R_j``), ``joints
    (N, 24, 3)``, ``global_rot (N, 22, 3, 3)``, ``obj_trans (N, 3)``, ``obj_rot (N, 4)`` wxyz (projected on
    SO(3)), ``contacts (N, 4)`` when modelled, and ``fps``.
    """
    seq = features_to_sequence(np.asarray(features, np.float64))
    glob = seq["rot_mats"]  # (N, 22, 3, 3)
    glob_q = matrix_to_quat(glob)
    out = {
        "root_trans": seq["joints"][:, 0].astype(np.float32),
        "root_rot": glob_q[:, 0].astype(np.float32),
        "local_rot": smpl24_local_from_global(glob_q).astype(np.float32),
        "joints": seq["joints"].astype(np.float32),
        "global_rot": glob.astype(np.float32),
        "obj_trans": seq["obj_trans"].astype(np.float32),
        "obj_rot": matrix_to_quat(project_to_rotation(seq["obj_rot"])).astype(np.float32),
        "fps": np.array(fps, np.float32),
    }
    if seq["contacts"] is not None:
        out["contacts"] = seq["contacts"].astype(np.float32)
    return out
