"""Run an expert over randomised scenes: evaluation figures and (optionally) recorded episodes.

Unbiased, deterministic episode sampling: with ``n_envs`` scenes and ``n`` wanted episodes each env
contributes its first ``ceil(n / n_envs)`` episodes and the first ``n`` in (episode index, env) order are
kept, so short (fallen) episodes are not over-represented; the result depends only on the seed.

Headline: ``strict_success_rate`` (each task's strict success, ``padhoi.sim.tasks``: sit seated upright with the feet
on the floor for 1 s, climb standing on the top for 1 s, carry lifted, delivered, released and standing at the end;
no fall); ``success_rate`` is the older any-frame figure (the pelvis or box within the goal radius once).

Object-interaction figures: ``lift_rate`` = fraction of episodes whose object centre rose at least
``LIFT_RATE_RISE`` (0.1 m) above its height at the episode's first frame (free objects only; the
terminal frame is not seen, the env auto-resets it), ``hands_on_rate`` = fraction of episodes with both
hands touching the object (simulator contacts) in at least ``HANDS_ON_FRAMES`` (10) frames, not
necessarily consecutive.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from padhoi.progress import progress_bar
from padhoi.rl.policy import ExpertPolicy
from padhoi.sim.configuration_sim import SimConfig, TaskConfig, default_task_config
from padhoi.sim.episode import EpisodeRecord

LIFT_RATE_RISE = (
    0.1  # m: an episode "lifted" its object when the centre rose this much above its start height
)
HANDS_ON_FRAMES = 10  # frames with both hands in contact for an episode to count in hands_on_rate


@dataclass
class EpisodeStats:
    env: int
    index: int  # episode index within its env
    success: bool
    fell: bool
    ret: float
    length: int
    style: float  # mean r_S over the episode's transitions (nan without a discriminator)
    lift: float = float("nan")  # max rise of the object centre above its start height, m (nan: fixed object)
    hands_on_frames: int = 0  # frames with both hands in contact with the object
    success_at_end: bool = (
        False  # success holds on the episode's last frame (not only a pass through the goal)
    )
    strict_success: bool = (
        False  # the task's strict success (Task.strict_condition held long enough, no fall)
    )


@dataclass
class EvalResult:
    episodes: list[EpisodeStats]
    records: list[EpisodeRecord] = field(default_factory=list)

    def figures(self) -> dict[str, float]:
        e = self.episodes
        if not e:
            return {"episodes": 0}
        style = [x.style for x in e if not math.isnan(x.style)]
        lifts = [x.lift for x in e if not math.isnan(x.lift)]
        extra = (
            {
                "lift_rate": float(np.mean([x >= LIFT_RATE_RISE for x in lifts])),
                "max_lift_m": float(np.max(lifts)),
            }
            if lifts
            else {}
        )
        return {
            "episodes": len(e),
            "strict_success_rate": float(np.mean([x.strict_success for x in e])),  # the headline figure
            "success_rate": float(np.mean([x.success for x in e])),  # any frame within the task's goal radius
            "success_at_end_rate": float(np.mean([x.success_at_end for x in e])),
            "clean_success_rate": float(
                np.mean([x.success and not x.fell for x in e])
            ),  # success, and no fall after it
            "fall_rate": float(np.mean([x.fell for x in e])),
            "episode_return": float(np.mean([x.ret for x in e])),
            "episode_length": float(np.mean([x.length for x in e])),
            "style_score": float(np.mean(style)) if style else float("nan"),
            "hands_on_rate": float(np.mean([x.hands_on_frames >= HANDS_ON_FRAMES for x in e])),
            **extra,
        }


def posture_figures(task: str, records: Sequence[EpisodeRecord]) -> dict[str, float]:
    """Naturalness figures of recorded episodes (``padhoi.metrics.posture``): mean foot skate (m/s) over episodes and
    the task's own posture figures (``Task.posture_figures``; sit: seated hip / knee / tilt / pelvis height, to compare
    with the reference set's ``seated_reference``)."""
    from padhoi.metrics.posture import foot_skate
    from padhoi.sim.tasks import get_task

    if not records:
        return {}
    skate = [foot_skate(r.body_pos, r.fps) for r in records]
    out = {"foot_skate_m_s": float(np.nanmean(skate)) if not np.isnan(skate).all() else float("nan")}
    return {**out, **get_task(task).posture_figures(records)}


def run_expert(
    policy: ExpertPolicy | Callable[[np.ndarray], np.ndarray],
    task: str,
    n_episodes: int,
    *,
    n_envs: int = 8,
    sim: SimConfig | None = None,
    task_config: TaskConfig | None = None,
    objects: Sequence[Any] | str | None = None,
    seed: int = 0,
    deterministic: bool = True,
    style_fn: Callable[[np.ndarray], np.ndarray] | None = None,
    record: bool = False,
    progress: bool = False,
    reset_state_fn: Any = None,
) -> EvalResult:
    """Roll ``policy`` for ``n_episodes`` episodes of ``task`` (fresh batched env, seeded).

    ``style_fn``: ``(B, 2F)`` AMP transitions → ``(B,)`` r_S (the discriminator) for the style score.
    ``record=True`` returns the kept episodes as :class:`EpisodeRecord` (D_phys format).
    """
    from padhoi.sim.vec_env import make_vec_env

    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    n_envs = max(1, min(n_envs, n_episodes))
    quota = math.ceil(n_episodes / n_envs)
    tcfg = task_config or default_task_config(task)
    venv = make_vec_env(
        task,
        n_envs,
        objects=objects,
        sim=sim,
        task_config=tcfg,
        seed=seed,
        reset_state_fn=reset_state_fn,
        record_episodes=record,
    )
    rng = np.random.default_rng(seed)
    try:
        obs = venv.reset()
        prev_amp = np.array(venv.last_amp_obs, copy=True)
        done_count = np.zeros(n_envs, int)
        style_sum = np.zeros(n_envs)
        style_n = np.zeros(n_envs)
        free_object = not venv.sim.task.fixed_object
        start_z = np.array(venv.sim.state.obj_pos[:, 2], copy=True)
        max_rise = np.zeros(n_envs)
        both_on = np.zeros(n_envs, int)
        kept: dict[tuple[int, int], EpisodeStats] = {}
        recs: dict[tuple[int, int], EpisodeRecord] = {}
        act_fn = policy.act if isinstance(policy, ExpertPolicy) else None
        bar = progress_bar(total=n_envs * quota, desc=f"{task} episodes", enabled=progress, leave=False)
        while (done_count < quota).any():
            if act_fn is not None:
                actions = act_fn(obs, deterministic=deterministic, rng=rng)
            else:
                actions = np.asarray(policy(obs), np.float32)
            obs, _rew, dones, infos = venv.step(actions)
            if style_fn is not None:
                nxt = np.stack(
                    [
                        inf["terminal_amp_obs"] if d else inf["amp_obs"]
                        for inf, d in zip(infos, dones, strict=False)
                    ]
                )
                style_sum += style_fn(np.concatenate([prev_amp, nxt], 1))
                style_n += 1
            prev_amp = np.array(venv.last_amp_obs, copy=True)
            both_on += np.array([bool(np.all(inf["contacts"])) for inf in infos], int)
            live = ~np.asarray(dones, bool)  # done envs already hold their next episode's first frame
            max_rise[live] = np.maximum(max_rise[live], venv.sim.state.obj_pos[live, 2] - start_z[live])
            finished = venv.sim.pop_episodes() if record else []
            by_env = {}
            if record:  # completed_episodes are appended in env order within a step
                done_envs = [i for i, d in enumerate(dones) if d]
                by_env = dict(zip(done_envs, finished, strict=False))
            for i, d in enumerate(dones):
                if not d:
                    continue
                k = int(done_count[i])
                if k < quota:
                    ep = infos[i]["episode"]
                    kept[(i, k)] = EpisodeStats(
                        env=i,
                        index=k,
                        success=bool(ep["success"]),
                        fell=bool(infos[i]["fell"]),
                        ret=float(ep["r"]),
                        length=int(ep["l"]),
                        style=float(style_sum[i] / max(style_n[i], 1)) if style_fn else float("nan"),
                        lift=float(max_rise[i]) if free_object else float("nan"),
                        hands_on_frames=int(both_on[i]),
                        success_at_end=bool(ep.get("success_at_end", False)),
                        strict_success=bool(ep.get("strict_success", False)),
                    )
                    if record and i in by_env:
                        rec = by_env[i]
                        rec.figures.update({"style_score": kept[(i, k)].style} if style_fn else {})
                        recs[(i, k)] = rec
                    bar.update(1)
                done_count[i] += 1
                style_sum[i] = 0.0
                style_n[i] = 0
                start_z[i] = venv.sim.state.obj_pos[i, 2]
                max_rise[i] = 0.0
                both_on[i] = 0
        bar.close()
    finally:
        venv.close()
    order = sorted(kept, key=lambda ik: (ik[1], ik[0]))[:n_episodes]
    return EvalResult([kept[k] for k in order], [recs[k] for k in order if k in recs])


__all__ = ["EpisodeStats", "EvalResult", "run_expert"]
