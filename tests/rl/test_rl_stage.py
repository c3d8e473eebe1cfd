"""experts (shipped) and rollouts stages on tiny configs: episodes readable with read_episodes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from tiny_configs import tiny_train_config

from padhoi.rl.amp import AMPTrainer
from padhoi.rl.configuration_rl import ExpertsConfig, RolloutsConfig
from padhoi.rl.policy import ExpertPolicy
from padhoi.rl.stage import EXPERTS_STAGE, ROLLOUTS_STAGE, rollout_parts
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.episode import read_episodes
from padhoi.stage import StageContext

OBS_DIM = {"sit": 262, "carry": 268, "climb": 262}


def _ship_tiny_expert(folder, task, seed=0):
    """A small random-weight expert in the shipped format (policy.pt, disc.pt, manifest.json)."""
    import torch

    torch.manual_seed(seed)
    folder.mkdir(parents=True, exist_ok=True)
    pol = ExpertPolicy(task, OBS_DIM[task], 32, (16,), "relu", log_std=np.full(32, -1.0))
    pol.save(folder / "policy.pt")
    amp = AMPTrainer(np.random.default_rng(seed).standard_normal((64, 184)).astype(np.float32), hidden=(8,))
    amp.save_scorer(folder / "disc.pt")
    (folder / "manifest.json").write_text(
        json.dumps({"task": task, "samples_seen": 0, "success_rate": 0.0, "command": "tests/rl fixture"})
    )


@pytest.fixture
def shipped(tmp_path):
    root = tmp_path / "shipped"
    _ship_tiny_expert(root / "sit", "sit")
    return root


def _run(spec, cfg, inputs, out):
    out.mkdir(parents=True, exist_ok=True)
    ctx = StageContext(config=cfg, inputs=inputs, out_dir=out, shared={"sim": SimConfig()})
    ctx.part_figures = [spec.run_part(ctx, i) for i in range(spec.num_parts(ctx))]
    return spec.run(ctx)


def test_experts_shipped_then_rollouts(tmp_path, shipped):
    ecfg = ExpertsConfig(source="shipped", tasks=("sit",), eval_episodes=2, shipped_dir=str(shipped))
    efig = _run(EXPERTS_STAGE, ecfg, {}, tmp_path / "experts")
    assert efig["tasks"]["sit"]["episodes"] == 2
    assert 0.0 <= efig["tasks"]["sit"]["success_rate"] <= 1.0
    assert (tmp_path / "experts" / "sit" / "policy.pt").exists()

    rcfg = RolloutsConfig(
        tasks=("sit",),
        episodes={"sit": 5},
        episodes_per_chunk=3,
        n_envs=3,
        video=True,
        drop_falls=True,
        video_size=(96, 128),
    )
    assert [(t, k, n) for t, k, n in rollout_parts(rcfg)] == [("sit", 0, 3), ("sit", 1, 2)]
    out = tmp_path / "rollouts"
    fig = _run(ROLLOUTS_STAGE, rcfg, {"experts": tmp_path / "experts"}, out)
    eps = read_episodes(out)
    assert len(eps) == 5 == fig["episodes"]
    rows = json.loads((out / "episodes.json").read_text())
    assert len(rows) == 5
    for e, r in zip(eps, rows, strict=False):
        assert e.task == "sit" and e.actions.shape[1] == 32
        assert r["kept"] == (not e.fell) and e.figures["kept"] == float(not e.fell)  # marked, not deleted
        assert r["success"] == e.success
        assert (
            0 <= e.figures["hands_on_frames"] <= e.num_frames and "max_lift_m" not in e.figures
        )  # the chair is fixed
        assert e.figures["success_frames"] == 0 or e.success  # frames at the goal imply the success flag
        assert not e.figures["success_at_end"] or e.figures["success_frames"] >= 1
    v = fig["tasks"]["sit"]["video"]
    assert v["renderer"] in ("egl", "osmesa", "matplotlib") and (out / v["file"]).stat().st_size > 0
    assert fig["tasks"]["sit"]["episodes"] == 5
    assert 0.0 <= fig["tasks"]["sit"]["fall_rate"] <= 1.0
    assert 0.0 <= fig["tasks"]["sit"]["success_at_end_rate"] <= fig["tasks"]["sit"]["success_rate"]
    assert json.loads((out / "index.json").read_text())["episodes"] == 5

    # deterministic per seed: the same chunk again gives identical frames
    again = tmp_path / "again"
    _run(ROLLOUTS_STAGE, rcfg, {"experts": tmp_path / "experts"}, again)
    for a, b in zip(eps, read_episodes(again), strict=False):
        np.testing.assert_array_equal(a.body_pos, b.body_pos)


def test_experts_shipped_missing_weights_is_a_clear_error(tmp_path):
    cfg = ExpertsConfig(source="shipped", tasks=("climb",), shipped_dir=str(tmp_path / "none"))
    ctx = StageContext(config=cfg, inputs={}, out_dir=tmp_path / "o", shared={})
    with pytest.raises(FileNotFoundError, match="source='train'"):
        EXPERTS_STAGE.run_part(ctx, 0)


def test_experts_train_mode_resumes_and_writes_manifest(tmp_path):
    from padhoi.rl.configuration_rl import CurriculumStage

    tiny = tiny_train_config(
        disc_updates=1,
        total_samples=32,
        eval_every_samples=32,
        curriculum=(CurriculumStage(name="full", until_samples=10**9),),
    )
    cfg = ExpertsConfig(
        source="train",
        tasks=("climb",),
        train={"climb": tiny},
        eval_episodes=2,
        checkpoint_dir=str(tmp_path / "ckpt"),
    )
    fig = _run(EXPERTS_STAGE, cfg, {}, tmp_path / "experts")
    man = json.loads((tmp_path / "experts" / "climb" / "manifest.json").read_text())
    assert man["samples_seen"] == 32 and man["task"] == "climb" and "DeepMimic" in man["reference"]
    assert fig["tasks"]["climb"]["episodes"] == 2
    # a second stage run with a larger budget continues the same checkpoint
    cfg2 = cfg.model_copy(update={"train": {"climb": tiny.model_copy(update={"total_samples": 64})}})
    _run(EXPERTS_STAGE, cfg2, {}, tmp_path / "experts2")
    state = json.loads((tmp_path / "ckpt" / "climb" / "latest" / "state.json").read_text())
    assert state["samples"] == 64


def test_shipped_weights_join_the_experts_key(tmp_path):
    """Replacing shipped weights must recompute the experts stage (they are inputs from outside the store)."""
    import shutil

    from padhoi.pipeline import Pipeline, load_config
    from padhoi.rl.stage import ASSET_DIR

    ship = tmp_path / "ship"
    shutil.copytree(ASSET_DIR, ship)
    cfg = load_config("smoke", [f"experts.shipped_dir={ship}", f"store.root={tmp_path / 'store'}"])
    pipe = Pipeline(cfg)
    objects_ref = pipe.store.ref("objects", "0" * 64)
    key1 = pipe.plan("experts", {"objects": objects_ref}).key
    (ship / "sit" / "manifest.json").write_text((ship / "sit" / "manifest.json").read_text() + "\n")
    assert pipe.plan("experts", {"objects": objects_ref}).key != key1


def test_rollout_scenes_override_the_paper_ranges(tmp_path, shipped):
    """``rollouts.scenes.<task>`` sets that task's scene randomisation (checked per episode) and is recorded."""
    ecfg = ExpertsConfig(source="shipped", tasks=("sit",), eval_episodes=1, shipped_dir=str(shipped))
    _run(EXPERTS_STAGE, ecfg, {}, tmp_path / "experts")
    rcfg = RolloutsConfig(
        tasks=("sit",),
        episodes={"sit": 3},
        episodes_per_chunk=3,
        n_envs=3,
        video=False,
        scenes={"sit": {"start_distance": [2.9, 3.0], "episode_frames": 20}},
    )
    fig = _run(ROLLOUTS_STAGE, rcfg, {"experts": tmp_path / "experts"}, tmp_path / "rollouts")
    assert fig["tasks"]["sit"]["scenes"]["start_distance"] == [2.9, 3.0]
    for ep in read_episodes(tmp_path / "rollouts"):
        start = ep.body_pos[0, 0, :2] - np.asarray(ep.object_params["initial_object_pos"][:2])
        assert 2.9 - 1e-6 <= np.linalg.norm(start) <= 3.0 + 0.02  # the pelvis starts where the scene says
        assert ep.num_frames <= 20
    assert RolloutsConfig().task_config("sit").start_distance == (1.0, 3.0)  # default: the paper's
    with pytest.raises(ValueError, match=r"(?s)scenes\.climb\.start_dist"):
        RolloutsConfig(scenes={"climb": {"start_dist": [0.5, 1.0]}})
    with pytest.raises(ValueError, match=r"scenes\.sit\.task"):
        RolloutsConfig(scenes={"sit": {"task": "climb"}})


def test_carry_rollouts_from_held_starts_begin_with_the_box_in_the_hands(tmp_path):
    """rollouts.held_starts.carry: every episode starts at a held-and-lifted frame of the OMOMO clip (box in both
    hands, off the floor); the per-task figures say so. Other tasks and bad clip names are refused."""
    pytest.importorskip("holosoma_retargeting")
    from padhoi.objects.configuration_objects import ObjectsConfig
    from padhoi.objects.library import build_library, write_library

    lib = build_library(
        ObjectsConfig.model_validate(
            {
                "boxes": {"count": 1},
                "tables": {"count": 0},
                "chairs": {"count": 0},
                "platforms": {"count": 0},
                "bps_points": 64,
                "bps_surface_samples": 2000,
                "sdf_grid_resolution": 16,
                "include_omomo_largebox": True,
            }
        )
    )
    objects = write_library(lib, tmp_path / "objects")
    _ship_tiny_expert(tmp_path / "experts" / "carry", "carry")
    rcfg = RolloutsConfig(
        tasks=("carry",),
        episodes={"carry": 2},
        episodes_per_chunk=2,
        n_envs=2,
        video=False,
        held_starts={"carry": "omomo_demo:sub3_largebox_003"},
        scenes={"carry": {"episode_frames": 8}},
    )
    assert rcfg.task_config("carry").rsi_prob == 1.0
    fig = _run(
        ROLLOUTS_STAGE, rcfg, {"experts": tmp_path / "experts", "objects": objects}, tmp_path / "rollouts"
    )
    assert fig["tasks"]["carry"]["starts"].startswith("held-and-lifted frames")
    eps = read_episodes(tmp_path / "rollouts")
    assert len(eps) == 2
    for e in eps:
        assert e.object_id == "omomo_largebox" and e.num_frames == 8
        assert (
            e.obj_pos[0, 2] > 0.25
        )  # first frame: the box (0.41 m tall, centre 0.20 m at rest) is up in the hands
    with pytest.raises(ValueError, match="held_starts.sit"):
        RolloutsConfig(held_starts={"sit": "omomo_demo:sub3_largebox_003"})
    with pytest.raises(ValueError, match="omomo_demo:<clip>"):
        RolloutsConfig(held_starts={"carry": "sub3_largebox_003"})
    with pytest.raises(
        ValueError, match="held out for evaluation"
    ):  # refused at config validation, not at run time
        RolloutsConfig(held_starts={"carry": "omomo_demo:sub10_largebox_049"})
