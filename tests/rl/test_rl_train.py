"""Training resumes from its checkpoint (sample counter, discriminator, evaluations continue)."""

from __future__ import annotations

import json
import shlex

import numpy as np
import pytest
from tiny_configs import synthetic_reference, tiny_train_config

from padhoi.rl.configuration_rl import CurriculumStage, ExpertsConfig, TaskTrainConfig
from padhoi.rl.curriculum import stage_at, stage_task_config
from padhoi.rl.policy import ExpertPolicy
from padhoi.rl.train import ExpertTrainer


@pytest.fixture
def reference():
    return synthetic_reference()


def test_training_resumes_from_checkpoint(tmp_path, reference):
    cfg = tiny_train_config()
    tr = ExpertTrainer("sit", cfg, tmp_path, reference=reference)
    assert not tr.resumed
    out = tr.train(64)
    updates = tr.amp.updates
    tr.close()
    assert out["samples"] == 64
    state = json.loads((tmp_path / "sit" / "latest" / "state.json").read_text())
    assert state["samples"] == 64 and state["evals"]
    assert (tmp_path / "sit" / "best" / "policy.pt").exists()

    tr2 = ExpertTrainer("sit", cfg, tmp_path, reference=reference)
    assert tr2.resumed and tr2.samples == 64
    assert tr2.amp.updates == updates  # discriminator + its counter restored
    assert tr2.stage_index == 1  # curriculum position restored from the sample counter
    out2 = tr2.train(128)
    tr2.close()
    assert out2["samples"] == 128  # continued, not restarted (a restart would stop at 64)
    state2 = json.loads((tmp_path / "sit" / "latest" / "state.json").read_text())
    assert state2["samples"] == 128 and len(state2["evals"]) > len(state["evals"])
    assert state2["evals"][0] == state["evals"][0]
    pol = ExpertPolicy.load(tmp_path / "sit" / "best" / "policy.pt")
    assert pol.act(np.zeros((3, pol.obs_dim), np.float32)).shape == (3, 32)


def test_warm_start_copies_another_tasks_policy_then_resumes_itself(tmp_path, reference):
    """``init_from`` (fresh runs only): climb starts from sit's weights, normalisation and discriminator."""
    import torch

    cfg = tiny_train_config()
    src = ExpertTrainer("sit", cfg, tmp_path / "a", reference=reference)
    src.train(64)
    src.close()
    warm = ExpertTrainer(
        "climb", cfg, tmp_path / "b", reference=reference, init_from=tmp_path / "a" / "sit" / "latest"
    )
    assert not warm.resumed and warm.samples == 0 and warm.stage_index == 0
    for (name, a), b in zip(
        src.model.policy.state_dict().items(), warm.model.policy.state_dict().values(), strict=False
    ):
        assert torch.equal(a, b), name
    np.testing.assert_array_equal(warm.venv.obs_rms.mean, src.venv.obs_rms.mean)
    assert warm.amp.updates == src.amp.updates
    warm.train(64)
    warm.close()
    state = json.loads((tmp_path / "b" / "climb" / "latest" / "state.json").read_text())
    assert state["warm_start"] == {
        "from": str(tmp_path / "a" / "sit" / "latest"),
        "task": "sit",
        "samples": 64,
    }
    again = ExpertTrainer(
        "climb", cfg, tmp_path / "b", reference=reference, init_from=tmp_path / "a" / "sit" / "latest"
    )
    assert (
        again.resumed and again.samples == 64 and again.warm_start["task"] == "sit"
    )  # resume wins over init_from
    again.close()
    with pytest.raises(ValueError, match="observation/action shapes"):
        ExpertTrainer(
            "carry", cfg, tmp_path / "c", reference=reference, init_from=tmp_path / "a" / "sit" / "latest"
        )
    with pytest.raises(FileNotFoundError, match="init_from"):
        ExpertTrainer("climb", cfg, tmp_path / "d", reference=reference, init_from=tmp_path / "nowhere")


def test_curriculum_helpers():
    st = (
        CurriculumStage(name="a", until_samples=10, start_distance=(0.5, 1.0), face_object_prob=1.0),
        CurriculumStage(name="b", until_samples=20),
    )
    assert [stage_at(st, n) for n in (0, 9, 10, 19, 20, 10**6)] == [0, 0, 1, 1, 1, 1]
    tc = stage_task_config("carry", st[0])
    assert tc.start_distance == (0.5, 1.0) and tc.face_object_prob == 1.0 and tc.terminate_on_success
    assert stage_task_config("carry", st[1]).start_distance == (3.0, 4.0)  # paper default kept
    assert stage_task_config("carry", st[1]).max_top_height is None
    low = CurriculumStage(name="low", until_samples=5, max_top_height=0.3)
    assert stage_task_config("climb", low).max_top_height == 0.3
    hold = CurriculumStage(name="hold", until_samples=5, goal_distance=(0.4, 0.8), terminate_on_drop=True)
    tc = stage_task_config("carry", hold)
    assert tc.goal_distance == (0.4, 0.8) and tc.terminate_on_drop
    assert stage_task_config(
        "carry", CurriculumStage(name="clip", until_samples=5, rsi_clip_goal=True)
    ).rsi_clip_goal
    assert not stage_task_config("carry", st[1]).rsi_clip_goal
    assert (
        stage_task_config("carry", st[1]).goal_distance == (1.5, 3.0)
        and not stage_task_config("carry", st[1]).terminate_on_drop
    )
    with pytest.raises(ValueError, match="goal_distance"):
        CurriculumStage(name="bad", until_samples=5, goal_distance=(1.0, 0.5))


def test_stage_reward_weights_reach_the_env_and_are_checked_early(tmp_path, reference):
    deliver = CurriculumStage(
        name="deliver", until_samples=5, reward_weights={"walk_pos": 0.0, "carry_pos": 0.4}
    )
    assert stage_task_config("carry", deliver).reward_weights == {"walk_pos": 0.0, "carry_pos": 0.4}
    with pytest.raises(
        ValueError,
        match=r"(?s)stage 'deliver' of sit: .*unknown reward term\(s\) \['carry_pos', 'walk_pos'\]",
    ):
        stage_task_config("sit", deliver)
    bad = tiny_train_config().model_copy(
        update={
            "curriculum": (
                CurriculumStage(name="ok", until_samples=64),
                CurriculumStage(name="late", until_samples=10**9, reward_weights={"seat": 1.0}),
            )
        }
    )
    with pytest.raises(
        ValueError, match="stage 'late' of sit"
    ):  # refused before any sample, not when the stage starts
        ExpertTrainer("sit", bad, tmp_path, reference=reference)


def test_stage_tracking_reaches_the_env_and_evaluations_never_end_on_it(tmp_path, reference):
    track = CurriculumStage(
        name="track", until_samples=10**9, rsi_prob=1.0, tracking_weight=0.6, tracking_max_error_m=0.5
    )
    tc = stage_task_config("carry", track)
    assert (tc.tracking_weight, tc.tracking_max_error_m) == (0.6, 0.5)
    assert stage_task_config("carry", CurriculumStage(name="plain", until_samples=5)).tracking_weight == 0.0
    with pytest.raises(ValueError, match="tracking_weight"):
        CurriculumStage(name="bad", until_samples=5, tracking_weight=1.5)
    tr = ExpertTrainer(
        "carry",
        tiny_train_config().model_copy(update={"curriculum": (track,)}),
        tmp_path,
        reference=reference,
    )
    seen = []
    tr.evaluate = lambda n, seed=10_000, task_config=None, reset_state_fn=None: (
        seen.append(task_config) or {"samples": 0, "stage": "track", "success_rate": 0.0}
    )
    tr.evaluate_and_keep_best(2)
    tr.close()
    staged = [tc for tc in seen if tc is not None]
    assert staged and all(tc.tracking_max_error_m is None for tc in staged)  # figures on whole episodes


def test_warm_start_from_a_shipped_expert_folder_then_critic_warmup(tmp_path, reference):
    """``init_from`` a folder with only ``policy.pt`` + ``disc.pt`` (what the repo ships): the actor, log std, observation
    normaliser and discriminator carry over; for ``critic_warmup_samples`` PPO updates only the critic."""
    import torch

    cfg = tiny_train_config(critic_warmup_samples=64)
    src = ExpertTrainer("sit", cfg, tmp_path / "a", reference=reference)
    src.train(64)
    shipped = tmp_path / "shipped"
    src.expert().save(shipped / "policy.pt")
    src.amp.save_scorer(shipped / "disc.pt")
    src.close()
    warm = ExpertTrainer("sit", cfg, tmp_path / "b", reference=reference, init_from=shipped)
    assert warm.actor_only_warm_start and warm.warm_start["kind"] == "expert" and warm.samples == 0
    obs = (
        np.random.default_rng(1).standard_normal((4, warm.venv.observation_space.shape[0])).astype(np.float32)
        * 2
    )
    want = ExpertPolicy.load(shipped / "policy.pt").act(obs)
    np.testing.assert_allclose(warm.expert().act(obs), want, atol=1e-6)
    for a, b in zip(src.amp.disc.state_dict().values(), warm.amp.disc.state_dict().values(), strict=False):
        assert torch.equal(a, b)
    actor0 = {k: v.clone() for k, v in warm.model.policy.state_dict().items()}
    warm.train(64)  # inside the warm-up: the actor stays, the critic learns
    after = warm.model.policy.state_dict()
    assert all(
        torch.equal(actor0[k], after[k])
        for k in actor0
        if k.startswith(("mlp_extractor.policy_net", "action_net", "log_std"))
    )
    assert not torch.equal(actor0["value_net.weight"], after["value_net.weight"])
    warm.train(128)  # past it: the actor trains too
    assert not torch.equal(actor0["action_net.weight"], warm.model.policy.state_dict()["action_net.weight"])
    warm.close()
    noisy = ExpertTrainer(
        "sit",
        cfg.model_copy(update={"warm_start_log_std": -1.5}),
        tmp_path / "e",
        reference=reference,
        init_from=shipped,
    )
    assert (
        float(noisy.model.policy.log_std.mean()) == pytest.approx(-1.5)
        and noisy.warm_start["log_std"] == -1.5
    )
    np.testing.assert_allclose(
        noisy.expert().act(obs), want, atol=1e-6
    )  # same mean actions, wider exploration
    noisy.close()
    held = ExpertTrainer(
        "sit", cfg.model_copy(update={"fixed_log_std": -2.0}), tmp_path / "f", reference=reference
    )
    held.train(128)  # past the warm-up: PPO updates the actor, never the held log std
    assert torch.all(held.model.policy.log_std == -2.0) and not held.model.policy.log_std.requires_grad
    held.close()
    wide = cfg.model_copy(update={"policy_hidden": (8,)})
    with pytest.raises(ValueError, match="policy_hidden"):
        ExpertTrainer("sit", wide, tmp_path / "c", reference=reference, init_from=shipped)
    with pytest.raises(ValueError, match="does not fit carry"):
        ExpertTrainer("carry", cfg, tmp_path / "d", reference=reference, init_from=shipped)


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="rsi_put_down_frac"):
        TaskTrainConfig(rsi_held_frac=0.8, rsi_put_down_frac=0.3)
    with pytest.raises(ValueError, match="batch_size"):
        TaskTrainConfig(n_envs=2, n_steps=4, batch_size=64)
    with pytest.raises(ValueError, match="until_samples"):
        TaskTrainConfig(
            curriculum=(
                CurriculumStage(name="a", until_samples=5),
                CurriculumStage(name="b", until_samples=5),
            )
        )
    with pytest.raises(ValueError, match="tasks"):
        ExpertsConfig(tasks=("sit", "sit"))
    with pytest.raises(ValueError):
        ExpertsConfig(sorce="train")  # unknown key


def test_ship_command_writes_manifest(tmp_path, reference):
    from typer.testing import CliRunner

    from padhoi.rl.cli import app

    tr = ExpertTrainer("climb", tiny_train_config(), tmp_path / "ckpt", reference=reference)
    tr.train(64)
    tr.close()
    ship = ["ship", "--task", "climb", "--checkpoint-dir", str(tmp_path / "ckpt"), "--no-naturalness"]
    few = CliRunner().invoke(app, [*ship, "--dest", str(tmp_path / "assets"), "--episodes", "2"])
    assert (
        few.exit_code != 0 and "50" in few.output and not (tmp_path / "assets").exists()
    )  # too few for a decision
    res = CliRunner().invoke(app, [*ship, "--dest", str(tmp_path / "assets"), "--episodes", "2", "--force"])
    assert res.exit_code == 0, res.output
    man = json.loads((tmp_path / "assets" / "climb" / "manifest.json").read_text())
    assert (
        man["samples_seen"] == 64
        and man["eval_episodes"] == 2
        and 0 <= man["strict_success_rate"] <= man["success_rate"] <= 1
    )
    assert man["config"]["n_envs"] == 2 and man["command"].startswith("padhoi experts ship")
    assert man["ship_decision"]["shipped_before"] is None and man["ship_decision"]["beats_shipped"]
    assert (tmp_path / "assets" / "climb" / "policy.pt").exists() and (
        tmp_path / "assets" / "climb" / "disc.pt"
    ).exists()
    # the recorded command reproduces the manifest's figures (deterministic evaluation)
    again = shlex.split(man["command"].removeprefix("padhoi experts "))
    again[again.index("--dest") + 1] = str(tmp_path / "assets_again")
    assert CliRunner().invoke(app, again).exit_code == 0
    man2 = json.loads((tmp_path / "assets_again" / "climb" / "manifest.json").read_text())
    assert {k: man2[k] for k in ("strict_success_rate", "success_rate", "fall_rate", "episode_return")} == {
        k: man[k] for k in ("strict_success_rate", "success_rate", "fall_rate", "episode_return")
    }
    # the same weights again: no better than the shipped expert on the same fixed evaluation -> not shipped
    before = (tmp_path / "assets" / "climb" / "manifest.json").read_text()
    same = CliRunner().invoke(app, [*ship, "--dest", str(tmp_path / "assets"), "--episodes", "50"])
    assert same.exit_code == 0 and '"shipped": false' in same.output
    assert (tmp_path / "assets" / "climb" / "manifest.json").read_text() == before
    held = CliRunner().invoke(
        app,
        [
            "ship",
            "--task",
            "climb",
            "--checkpoint-dir",
            str(tmp_path / "ckpt"),
            "--dest",
            str(tmp_path / "assets2"),
            "--episodes",
            "2",
            "--force",
            "--held-starts",
            "omomo_demo:sub3_largebox_003",
        ],
    )
    assert held.exit_code != 0 and "--objects" in held.output and not (tmp_path / "assets2").exists()

    # evaluate on another scene distribution (TaskConfig overrides), recorded in the output; bad JSON is refused
    folder = str(tmp_path / "assets" / "climb")
    res = CliRunner().invoke(
        app,
        [
            "evaluate",
            "--task",
            "climb",
            "--folder",
            folder,
            "--episodes",
            "2",
            "--n-envs",
            "2",
            "--scene",
            '{"start_distance": [0.3, 0.6], "episode_frames": 5}',
        ],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.output[res.output.index("{") :])
    assert out["episodes"] == 2 and out["episode_length"] <= 5 and "start_distance" in out["scene"]
    bad = CliRunner().invoke(app, ["evaluate", "--task", "climb", "--folder", folder, "--scene", "[1, 2]"])
    assert bad.exit_code != 0 and "--scene" in bad.output
    unknown = CliRunner().invoke(
        app, ["evaluate", "--task", "climb", "--folder", folder, "--scene", '{"start_dist": [1, 2]}']
    )
    assert unknown.exit_code != 0 and "start_dist" in unknown.output  # one clear line, no traceback


def test_export_checkpoint_turns_latest_into_a_shippable_folder(tmp_path, reference):
    """``latest`` (ppo.zip + vecnormalize.pkl + amp.pt) gains policy.pt + disc.pt equal to the live trainer's."""
    from padhoi.rl.amp import load_discriminator
    from padhoi.rl.training_checkpoint import export_checkpoint

    tr = ExpertTrainer("sit", tiny_train_config(), tmp_path, reference=reference)
    tr.train(32)
    latest = tmp_path / "sit" / "latest"
    assert not (latest / "policy.pt").exists()
    export_checkpoint(latest)
    obs = np.random.default_rng(2).standard_normal((3, tr.venv.observation_space.shape[0])).astype(np.float32)
    np.testing.assert_allclose(
        ExpertPolicy.load(latest / "policy.pt").act(obs), tr.expert().act(obs), atol=1e-6
    )
    np.testing.assert_allclose(
        load_discriminator(latest / "disc.pt").style_reward(reference.transitions[:8]),
        tr.amp.style_reward(reference.transitions[:8]),
        atol=1e-6,
    )
    tr.close()
    with pytest.raises(FileNotFoundError, match="ppo.zip"):
        export_checkpoint(tmp_path / "empty")


def test_exported_expert_matches_sb3_policy(tmp_path, reference):
    tr = ExpertTrainer("carry", tiny_train_config(), tmp_path, reference=reference)
    tr.train(32)
    obs = (
        np.random.default_rng(0).standard_normal((5, tr.venv.observation_space.shape[0])).astype(np.float32)
        * 3
    )
    want, _ = tr.model.predict(tr.venv.normalize_obs(obs), deterministic=True)
    got = tr.expert().act(obs, deterministic=True)
    tr.close()
    np.testing.assert_allclose(got, np.clip(want, -1, 1), atol=1e-5)


def test_carry_with_held_rsi_reports_hold_figures(tmp_path, omomo_largebox):
    """rsi_held_frac > 0: every evaluation adds the hold figures (episodes from held-and-lifted clip frames,
    ended by a drop), and the held sampler only returns frames where both hands hold the lifted box."""
    from padhoi.rl.training_reference import load_reference
    from padhoi.sim.configuration_sim import SimConfig

    box = omomo_largebox
    clip = "omomo_demo:sub3_largebox_003"
    ref = load_reference(SimConfig(num_threads=1), ("walk",), (clip,), 1.0, [box], "carry", rsi_held_frac=0.5)
    st = ref.sample_held_state(np.random.default_rng(0))
    assert st.lifted and st.contacts.all()
    cfg = tiny_train_config(rsi_clips=(clip,), rsi_held_frac=0.5)
    tr = ExpertTrainer("carry", cfg, tmp_path, reference=ref, objects=[box])
    fig = tr.evaluate_and_keep_best(2)
    tr.close()
    assert (
        1 <= fig["hold_episode_length"] < 300
    )  # an untrained policy lets the box drop: the episode ends early
    assert 0.0 <= fig["hold_success_rate"] <= 1.0
    assert "train_rsi_object_frac" in fig


def test_train_figures_report_the_training_episodes_success(tmp_path, reference):
    from collections import deque

    tr = ExpertTrainer("sit", tiny_train_config(), tmp_path, reference=reference)
    assert "train_success_rate" not in tr.train_rsi_figures()  # no finished episode yet
    tr.model.ep_info_buffer = deque(
        [
            {"r": 1.0, "l": 10, "success": 1.0, "rsi_object": 0.0},
            {"r": 0.0, "l": 30, "success": 0.0, "rsi_object": 1.0, "rsi_lift_frac": 0.5},
            {"r": 0.0, "l": 20, "success": 0.0, "rsi_object": 0.0},
        ]
    )
    fig = tr.train_rsi_figures()
    tr.close()
    assert fig["train_success_rate"] == pytest.approx(1 / 3)
    assert fig["train_rsi_object_frac"] == pytest.approx(1 / 3) and fig["train_rsi_episode_length"] == 30


def test_references_command_writes_the_reference_set_manifest(tmp_path):
    from typer.testing import CliRunner

    from padhoi.rl.cli import app

    out = tmp_path / "refs.json"
    cfg = json.dumps({"reference_clips": ["walk", "authored:sit_down"], "rsi_clips": ["authored:sit_down"]})
    res = CliRunner().invoke(app, ["references", "--task", "sit", "--config-json", cfg, "--out", str(out)])
    assert res.exit_code == 0, res.output
    man = json.loads(out.read_text())
    assert (
        man["sources"] == ["authored", "deepmimic"] and man["passed"] == len(man["clips"]) == 9
    )  # walk + 8 chairs
    bad = CliRunner().invoke(app, ["references", "--task", "sit", "--folder", str(tmp_path / "nothing")])
    assert bad.exit_code != 0 and "--folder" in bad.output


@pytest.mark.parametrize(
    "task,clip", [("sit", "authored:sit_down"), ("climb", "climb_demo:mocap_climb_seq_3")]
)
def test_training_with_task_motion_references(tmp_path, task, clip):
    """Authored sit clips and IK'd climbing mocap as AMP reference + object-aware RSI on fixed objects, with tracking:
    the reference holds their transitions, resets start from their frames at their objects, and PPO+AMP steps run."""
    from padhoi.rl.training_reference import load_reference
    from padhoi.sim.configuration_sim import SimConfig
    from padhoi.sim.rsi_state import InteractionState

    sim = SimConfig(num_threads=1)
    walk_only = load_reference(sim, ("walk",), (), 1.0, None, task)
    ref = load_reference(sim, ("walk", clip), (clip,), 1.0, None, task)
    assert len(ref.transitions) > len(walk_only.transitions)
    st = ref.sample_state(np.random.default_rng(0))
    assert isinstance(st, InteractionState) and st.reference is not None
    assert ref.trigger_states and all(
        s.frame == 0 for s in ref.trigger_states.values()
    )  # one start pose per object
    cfg = tiny_train_config(rsi_clips=(clip,), reference_clips=("walk", clip)).model_copy(
        update={
            "curriculum": (
                CurriculumStage(
                    name="track",
                    until_samples=10**9,
                    rsi_prob=1.0,
                    tracking_weight=0.5,
                    terminate_on_success=False,
                ),
            )
        }
    )
    tr = ExpertTrainer(task, cfg, tmp_path, sim=sim, reference=ref)
    tr.train(64)
    assert tr.samples >= 64 and tr.raw_env.sim.rsi_object.all() and tr.raw_env.sim.tracking.tracked.all()
    tr.close()


def test_every_shipped_training_recipe_validates():
    """configs/experts/<task>_*.toml: a TaskTrainConfig diff (its extends chain resolved) whose stages give valid
    TaskConfigs for that task."""
    from pathlib import Path

    from padhoi.rl.configuration_rl import load_recipe

    files = sorted((Path(__file__).resolve().parents[2] / "configs" / "experts").glob("*.toml"))
    assert files and not list(files[0].parent.glob("*.json"))  # one format for recipes
    for f in files:
        task = f.stem.split("_")[0]
        cfg = load_recipe(f.stem)
        for st in cfg.stages(task):
            stage_task_config(task, st)  # reward_weights / scene fields checked against the task


def test_recipes_are_diffs_that_extend_and_refuse_loops(tmp_path):
    from padhoi.rl.configuration_rl import load_recipe

    base = load_recipe("sit_authored")
    child = load_recipe("sit_reverse")
    assert (
        child.reference_clips == base.reference_clips and child.curriculum != base.curriculum
    )  # inherited / own
    assert load_recipe("sit_reverse", total_samples=5).total_samples == 5
    (tmp_path / "a.toml").write_text(f'extends = "{tmp_path / "b.toml"}"\n')
    (tmp_path / "b.toml").write_text(f'extends = "{tmp_path / "a.toml"}"\nn_envs = 8\n')
    with pytest.raises(ValueError, match="loops back to itself"):
        load_recipe(str(tmp_path / "a.toml"))
    with pytest.raises(ValueError, match="unknown expert recipe 'nope'"):
        load_recipe("nope")
    assert TaskTrainConfig.model_validate({"power_coef": 1e-5}) == TaskTrainConfig()  # legacy manifests
    with pytest.raises(ValueError, match="power_coef=0.001"):
        TaskTrainConfig.model_validate({"power_coef": 1e-3})


def test_compact_checkpoint_resumes_without_the_replay(tmp_path, reference):
    from padhoi.rl.training_checkpoint import compact_checkpoint

    tr = ExpertTrainer("sit", tiny_train_config(), tmp_path / "run", reference=reference)
    tr.train(64)
    tr.close()
    out = compact_checkpoint(tmp_path / "run" / "sit" / "latest", tmp_path / "repo" / "sit" / "latest")
    from padhoi.safe_load import load_torch

    amp = load_torch(out / "amp.pt", map_location="cpu")
    assert len(amp["replay"]) == 0 and (out / "ppo.zip").exists()
    tr2 = ExpertTrainer("sit", tiny_train_config(), tmp_path / "repo", reference=reference)
    assert tr2.resumed and tr2.samples == 64
    tr2.train(128)
    assert tr2.samples >= 128
    tr2.close()
    with pytest.raises(FileNotFoundError, match="not a training checkpoint"):
        compact_checkpoint(tmp_path / "nothing", tmp_path / "x")


def test_replay_starts_some_episodes_from_earlier_stages_scenes(tmp_path, reference):
    """``CurriculumStage.replay``: the training env draws that fraction of its starts from an earlier stage's scene
    config (here: 0.5–1.0 m starts while the active stage starts 3–4 m away)."""
    from padhoi.rl.curriculum import replay_configs

    stages = (
        CurriculumStage(name="near", until_samples=32, start_distance=(0.5, 1.0)),
        CurriculumStage(name="far", until_samples=10**9, start_distance=(3.0, 4.0), replay=0.5),
    )
    cfgs, prob = replay_configs("sit", stages, 1)
    assert prob == 0.5 and [c.start_distance for c in cfgs] == [(0.5, 1.0)]
    assert replay_configs("sit", stages, 0) == ([], 0.0)
    tr = ExpertTrainer("sit", tiny_train_config(curriculum=stages), tmp_path, reference=reference)
    tr.apply_stage(10**6)  # the far stage is active
    sim = tr.raw_env.sim
    assert sim.replay_prob == 0.5 and sim.replay_cfgs[0].start_distance == (0.5, 1.0)
    import numpy as np

    distances = []
    for _ in range(40):
        sim.reset_env(0)
        distances.append(float(np.linalg.norm(sim.scenes[0].data.qpos[:2] - sim.goal[0][:2])))
    near = sum(d < 2.0 for d in distances)
    assert 8 <= near <= 32, distances  # about half the starts are the near stage's, the rest the far stage's
    assert 8 <= len(distances) - near
