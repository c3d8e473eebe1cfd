"""Expert evaluation figures: lift_rate and hands_on_rate (known answers, and through run_expert)."""

import math

import numpy as np
import pytest
from tiny_configs import synthetic_reference, tiny_train_config

import padhoi.sim.vec_env as vec_env
from padhoi.rl.evaluate import HANDS_ON_FRAMES, LIFT_RATE_RISE, EpisodeStats, EvalResult, run_expert
from padhoi.sim.configuration_sim import SimConfig, default_task_config


def _ep(lift, hands_on, success=False):
    return EpisodeStats(
        env=0,
        index=0,
        success=success,
        fell=False,
        ret=1.0,
        length=10,
        style=float("nan"),
        lift=lift,
        hands_on_frames=hands_on,
    )


def test_figures_known_answers():
    eps = [
        _ep(0.0, 0),
        _ep(LIFT_RATE_RISE + 0.01, HANDS_ON_FRAMES),
        _ep(0.05, HANDS_ON_FRAMES - 1),
        _ep(0.3, 40, True),
    ]
    fig = EvalResult(eps).figures()
    assert fig["lift_rate"] == 0.5 and fig["hands_on_rate"] == 0.5 and fig["success_rate"] == 0.25
    assert fig["max_lift_m"] == pytest.approx(0.3)
    fell_after = EpisodeStats(
        env=0,
        index=1,
        success=True,
        fell=True,
        ret=1.0,
        length=10,
        style=float("nan"),
        lift=0.3,
        hands_on_frames=40,
    )
    both = EvalResult([eps[-1], fell_after]).figures()
    assert (
        both["success_rate"] == 1.0 and both["clean_success_rate"] == 0.5
    )  # a success then a fall is not clean
    fixed = EvalResult([_ep(float("nan"), 12), _ep(float("nan"), 0)]).figures()  # sit/climb: no lift figures
    assert "lift_rate" not in fixed and fixed["hands_on_rate"] == 0.5


def test_run_expert_measures_the_box_rise(monkeypatch):
    """A policy that (test only) teleports env 0's box 0.3 m up once: exactly that episode counts as lifted."""
    made = {}

    def capture(*args, **kwargs):
        made["env"] = env = orig(*args, **kwargs)
        return env

    orig = vec_env.make_vec_env
    monkeypatch.setattr(vec_env, "make_vec_env", capture)
    calls = {"n": 0}

    def policy(obs):
        calls["n"] += 1
        if calls["n"] == 3:
            sc = made["env"].sim.scenes[0]
            sc.data.qpos[sc.obj_qpos_adr + 2] += 0.3
        return np.zeros((obs.shape[0], 32), np.float32)

    tc = default_task_config("carry", episode_frames=12)
    res = run_expert(policy, "carry", 4, n_envs=2, sim=SimConfig(num_threads=1), task_config=tc, seed=0)
    lifts = {(e.env, e.index): e.lift for e in res.episodes}
    assert lifts[(0, 0)] > 0.25 and all(v < 0.01 for k, v in lifts.items() if k != (0, 0))
    fig = res.figures()
    assert fig["lift_rate"] == 0.25 and fig["hands_on_rate"] == 0.0  # humanoid 3-4 m away never touches it


def test_run_expert_fixed_object_has_no_lift_figures():
    res = run_expert(
        lambda o: np.zeros((o.shape[0], 32), np.float32),
        "sit",
        2,
        n_envs=2,
        sim=SimConfig(num_threads=1),
        task_config=default_task_config("sit", episode_frames=5),
        seed=1,
    )
    assert all(math.isnan(e.lift) for e in res.episodes) and "lift_rate" not in res.figures()


def test_training_evaluation_adds_stage_scene_figures(tmp_path):
    """While a curriculum stage moves the scene, the train log also holds the figures on that stage's scenes."""
    from padhoi.rl.configuration_rl import CurriculumStage
    from padhoi.rl.train import ExpertTrainer

    cfg = tiny_train_config(
        eval_every_samples=32,
        curriculum=(
            CurriculumStage(name="near", until_samples=64, start_distance=(0.5, 0.9)),
            CurriculumStage(name="full", until_samples=10**9),
        ),
    )
    ref = synthetic_reference()
    tr = ExpertTrainer("carry", cfg, tmp_path, reference=ref)
    tr.train(96)
    tr.close()
    near = [e for e in tr.evals if e["stage"] == "near"]
    full = [e for e in tr.evals if e["stage"] == "full"]
    assert near and full
    assert {"stage_lift_rate", "stage_hands_on_rate", "stage_success_rate", "lift_rate"} <= set(near[0])
    assert not any(k.startswith("stage_") for k in full[0])  # paper scenes already: nothing extra
