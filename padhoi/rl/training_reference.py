"""The reference a training run learns from: AMP transitions and (object-aware) RSI start samplers.

:func:`load_reference` turns the config's clip names (``padhoi.motion.clip_ref``: DeepMimic names,
``omomo_demo:<clip>``, ``authored:<clip>``, ``climb_demo:<clip>|all``) into a :class:`Reference`: the AMP reference
transitions ``(M, 2F)`` (pairs of consecutive AMP feature frames, ``padhoi.sim.observations.amp_features`` layout) and
samplers of simulator start states (humanoid ``qpos``/``qvel``, or an ``InteractionState`` that also places the object;
world frame, metres, radians).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from padhoi.sim.configuration_sim import SimConfig


@dataclass
class Reference:
    """AMP reference transitions ``(M, 2F)``, an optional RSI sampler ``fn(rng) -> (qpos, qvel)`` (or an
    ``InteractionState``), and, with object-aware RSI, a sampler of held-and-lifted clip frames only (hold evaluation)."""

    transitions: np.ndarray
    sample_state: Any = None
    source: str = ""
    sample_held_state: Any = None
    # object id -> frame 0 of its first RSI clip (authored sit, IK'd climb): where TaskConfig.tracking_trigger_m starts
    # tracking in episodes that did not start from a clip
    trigger_states: dict[str, Any] | None = None


def load_reference(
    sim: SimConfig,
    clips: Sequence[str] | None = None,
    rsi_clips: Sequence[str] = (),
    rsi_clip_frac: float = 1.0,
    objects: Any = None,
    task: str = "carry",
    rsi_held_frac: float = 0.0,
    rsi_put_down_frac: float = 0.0,
) -> Reference:
    """Clips played back in the simulator (``padhoi.sim.reference``): DeepMimic names,
    ``omomo_demo:<clip>`` real mocap, ``authored:<clip>`` (``padhoi.sim.authored``, made from the objects' chairs) and
    ``climb_demo:<clip>|all`` (climbing mocap by IK onto the objects' platforms, ``padhoi.sim.climb_reference``) for
    AMP; ``rsi_clips`` (any but DeepMimic names) add object-aware RSI
    states (fraction ``rsi_clip_frac`` of RSI resets; of those, ``rsi_held_frac`` from held-and-lifted
    frames only and ``rsi_put_down_frac`` from the lowering phase before the clip's put-down). ``objects`` as for
    ``make_vec_env``."""
    from padhoi.motion.clip_ref import AUTHORED, CLIMB_DEMO, DEEPMIMIC, OMOMO_DEMO, ClipRef
    from padhoi.sim.authored import AuthoredReference
    from padhoi.sim.interaction_reference import InteractionReference
    from padhoi.sim.reference import ReferenceMotion, load_interaction_records

    names = (
        [ClipRef.parse(c) for c in clips] if clips else []
    )  # a ValueError names a malformed or unknown-kind clip
    rsi = [ClipRef.parse(c) for c in rsi_clips]
    authored = [r.clip for r in names if r.kind == AUTHORED]
    authored_rsi = [r.clip for r in rsi if r.kind == AUTHORED]
    climb = [r for r in names if r.kind == CLIMB_DEMO]
    climb_rsi = [r for r in rsi if r.kind == CLIMB_DEMO]
    mocap = [r for r in names if r.kind == OMOMO_DEMO]
    mocap_rsi = [r for r in rsi if r.kind == OMOMO_DEMO]
    deepmimic = [r.clip for r in names if r.kind == DEEPMIMIC]
    # clips None: every DeepMimic clip; only mocap/authored names: no DeepMimic clip (and no humanoid-only RSI)
    ref = (
        ReferenceMotion.from_deepmimic(tuple(deepmimic) or None, sim=sim) if deepmimic or not names else None
    )
    parts = [ref.amp_transitions()] if ref is not None else []
    inter = None
    objs = None
    if mocap or rsi_clips or authored or climb:
        from padhoi.sim.tasks import get_task
        from padhoi.sim.vec_env import _as_scene_objects

        objs = _as_scene_objects(objects, get_task(task))
    if mocap or mocap_rsi:
        recs = {
            r.name: r for r in load_interaction_records([str(r) for r in dict.fromkeys([*mocap, *mocap_rsi])])
        }
        inter = InteractionReference(list(recs.values()), objs, sim)
        parts += [
            np.stack([a[:-1], a[1:]], 1)
            for a, c in zip(inter.motion._amp, inter.motion.clips, strict=False)
            if ClipRef.from_record(c.name) in mocap
        ]
    made = None
    if authored or authored_rsi:  # task motion authored from the objects' geometry (padhoi.sim.authored)
        made = AuthoredReference(
            objs, tuple(dict.fromkeys([*authored, *authored_rsi])), sim, rsi_clips=authored_rsi
        )
        parts += [
            np.stack([a[:-1], a[1:]], 1)
            for a, c in zip(made.motion._amp, made.motion.clips, strict=False)
            if ClipRef.from_record(c.name).clip in authored
        ]
    climbs = None
    if (
        climb or climb_rsi
    ):  # joints-only climbing mocap turned into humanoid motion by IK (padhoi.sim.climb_reference)
        from padhoi.sim.climb_reference import ClimbMocapReference

        wanted = list(dict.fromkeys([*climb, *climb_rsi]))
        climbs = ClimbMocapReference(
            objs, sim, clips=None if any(r.is_all for r in wanted) else [r.clip for r in wanted]
        )
        if climb:
            parts.append(climbs.amp_transitions())
    if not parts:
        raise ValueError("reference: no AMP clips (reference_clips is empty)")
    pairs = np.asarray(np.concatenate(parts, 0), np.float32)
    sample = ref.sample_state if ref is not None else None
    triggers: dict[str, Any] = {}
    for src_ref in (made if authored_rsi else None, climbs if climb_rsi else None):
        if src_ref is not None:
            for k in src_ref.rsi_clip_indices():
                triggers.setdefault(src_ref.state_at(k, 0).object_id, src_ref.state_at(k, 0))
    sources = [
        x
        for x in (
            (inter if mocap_rsi else None),
            (made if authored_rsi else None),
            (climbs if climb_rsi else None),
        )
        if x is not None
    ]
    if sources:
        base = sample

        def sample(rng: np.random.Generator) -> Any:
            if base is None or rng.random() < rsi_clip_frac:
                src = sources[int(rng.integers(len(sources)))] if len(sources) > 1 else sources[0]
                u = rng.random() if (rsi_held_frac or rsi_put_down_frac) else 1.0
                return src.sample_state(
                    rng, held_only=u < rsi_held_frac + rsi_put_down_frac, lowering_only=u < rsi_put_down_frac
                )
            return base(rng)

    held = (lambda rng: inter.sample_state(rng, held_only=True)) if inter is not None and mocap_rsi else None
    return Reference(
        pairs.reshape(len(pairs), -1),
        sample,
        source=f"padhoi.sim.reference DeepMimic {deepmimic or ('all clips' if not names else [])} + mocap "
        f"{[str(r) for r in mocap]}"
        + (f" + authored {authored}" if authored else "")
        + (f" + climb IK {[str(r) for r in climb]}" if climb else "")
        + f" (AMP), object-aware RSI {list(rsi_clips)} (frac {rsi_clip_frac}, held {rsi_held_frac}"
        + (f", lowering {rsi_put_down_frac}" if rsi_put_down_frac else "")
        + ")",
        sample_held_state=held,
        trigger_states=triggers or None,
    )


def held_start_sampler(sim: SimConfig, clip: str, objects: Any, task: str = "carry") -> Any:
    """``fn(rng) -> InteractionState`` at a held-and-lifted frame of ``clip`` (``omomo_demo:<clip>``; ``objects``
    must hold the clip's object): every episode then starts with the object in both hands."""
    return load_reference(sim, (), (clip,), 1.0, objects, task).sample_held_state
