"""Scene layout: starts clear of the object's footprint, and the object-height curriculum."""

import mujoco
import numpy as np
import pytest

from padhoi.sim.configuration_sim import default_task_config
from padhoi.sim.scene import clear_of_footprint, sample_layout
from padhoi.sim.tasks import fallback_objects
from padhoi.sim.vec_env import BatchedHOISim


def _gap_to_rectangle(xy: np.ndarray, half: np.ndarray, yaw: float) -> float:
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.array([c * xy[0] + s * xy[1], -s * xy[0] + c * xy[1]])
    return float(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0)))


def test_clear_of_footprint_moves_only_starts_that_are_too_close():
    rng = np.random.default_rng(0)
    half = np.array([0.7, 0.3])
    for _ in range(200):
        yaw, r, ang = rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 1.5), rng.uniform(-np.pi, np.pi)
        xy = r * np.array([np.cos(ang), np.sin(ang)])
        out = clear_of_footprint(xy, half, yaw, 0.3)
        assert _gap_to_rectangle(out, half, yaw) >= 0.3 - 1e-9
        assert np.cross(np.append(xy, 0), np.append(out, 0))[2] == pytest.approx(0.0, abs=1e-9)  # same ray
        c, s = np.cos(yaw), np.sin(yaw)
        local = np.array([c * xy[0] + s * xy[1], -s * xy[0] + c * xy[1]])
        if np.max(np.abs(local) - half) >= 0.3:  # already outside the rectangle grown by 0.3 m: unchanged
            np.testing.assert_allclose(out, xy)
    assert np.linalg.norm(clear_of_footprint(np.zeros(2), half, 0.0, 0.3)) == pytest.approx(
        1.0
    )  # centre start


def test_close_climb_starts_never_penetrate_the_platform(sim_cfg):
    """Near-start curricula on 1 m platforms used to spawn ~23 % of humanoids inside the block."""
    cfg = default_task_config("climb", start_distance=(0.0, 0.8))
    sim = BatchedHOISim("climb", 4, sim=sim_cfg, task_config=cfg, seed=0)
    sim.seed(0)
    for _ in range(6):
        for i in range(4):
            sim.reset_env(i)
            m, d = sim.scenes[i].model, sim.scenes[i].data
            mujoco.mj_forward(m, d)
            obj = m.body("object").id
            for c in d.contact[: d.ncon]:
                b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
                assert not ((b1 == obj) != (b2 == obj) and min(b1, b2) != 0), (
                    "humanoid starts touching the platform"
                )
    layout = sample_layout(cfg, fallback_objects("climb", 1)[0], np.random.default_rng(1))
    assert (
        np.linalg.norm(layout.humanoid_xy) > 0.5 + 0.3 - 1e-9
    )  # 1 m platform: at least 0.3 m beyond its face


def test_max_top_height_restricts_the_drawn_objects(sim_cfg):
    objects = fallback_objects("climb", 8, seed=0)
    heights = sorted(o.top_height() for o in objects)
    limit = heights[2] + 1e-6
    sim = BatchedHOISim(
        "climb",
        2,
        objects=objects,
        sim=sim_cfg,
        task_config=default_task_config("climb", max_top_height=limit),
        seed=0,
    )
    drawn = set()
    for _ in range(20):
        sim.reset_env(0)
        drawn.add(int(sim.obj_index[0]))
    assert drawn and all(objects[k].top_height() <= limit for k in drawn)
    assert len(drawn) == 3
    sim.task_cfg = default_task_config("climb", max_top_height=heights[0] / 2)
    with pytest.raises(ValueError, match="max_top_height"):
        sim.reset_env(0)


def test_unseen_object_prob_draws_from_the_library_split(sim_cfg):
    objects = fallback_objects("sit", 6, seed=0)
    for o in objects[4:]:
        o.split = "unseen"
    for p, expect in ((0.0, {"seen"}), (1.0, {"unseen"}), (0.5, {"seen", "unseen"})):
        cfg = default_task_config("sit", unseen_object_prob=p)
        sim = BatchedHOISim("sit", 1, objects=objects, sim=sim_cfg, task_config=cfg, seed=0)
        drawn = set()
        for _ in range(30):
            sim.reset_env(0)
            drawn.add(objects[int(sim.obj_index[0])].split)
        assert drawn == expect, p
    for o in objects:
        o.split = "seen"
    sim.task_cfg = default_task_config("sit", unseen_object_prob=1.0)
    with pytest.raises(ValueError, match="unseen_object_prob=1.0 draws unseen objects but none"):
        sim.reset_env(0)


def test_front_arc_back_to_object_starts_stand_ready_to_sit():
    """A sit curriculum's first stage: in front of the chair (its +X), turned away from it, ± the jitter."""
    chair = fallback_objects("sit", 1)[0]
    cfg = default_task_config(
        "sit",
        start_distance=(0.6, 1.0),
        start_arc_deg=30.0,
        back_to_object_prob=1.0,
        start_yaw_jitter_deg=20.0,
    )
    rng = np.random.default_rng(3)
    for _ in range(200):
        lay = sample_layout(cfg, chair, rng)
        side = np.arctan2(lay.humanoid_xy[1], lay.humanoid_xy[0]) - lay.object_yaw
        assert abs(np.arctan2(np.sin(side), np.cos(side))) <= np.deg2rad(30.0) + 1e-9
        away = np.arctan2(
            lay.humanoid_xy[1], lay.humanoid_xy[0]
        )  # heading pointing away from the chair centre
        off = lay.humanoid_yaw - away
        assert abs(np.arctan2(np.sin(off), np.cos(off))) <= np.deg2rad(20.0) + 1e-9


def test_paper_layout_draws_are_unchanged_by_the_curriculum_fields():
    """Defaults keep the paper's random stream: the fixed evaluation's seeds give the same scenes as before."""
    chair = fallback_objects("sit", 1)[0]
    lay = sample_layout(default_task_config("sit"), chair, np.random.default_rng(11))
    rng = np.random.default_rng(11)
    obj_yaw = rng.uniform(-np.pi, np.pi)
    r, ang = rng.uniform(1.0, 3.0), rng.uniform(-np.pi, np.pi)
    rng.random()
    assert lay.object_yaw == obj_yaw
    assert np.hypot(*lay.humanoid_xy) == pytest.approx(max(r, np.hypot(*lay.humanoid_xy)))
    assert lay.humanoid_yaw == pytest.approx(rng.uniform(-np.pi, np.pi))
    assert np.arctan2(lay.humanoid_xy[1], lay.humanoid_xy[0]) == pytest.approx(ang)


def test_face_plus_back_probability_above_one_is_refused():
    with pytest.raises(ValueError, match="face_object_prob \\+ back_to_object_prob"):
        default_task_config("sit", face_object_prob=0.7, back_to_object_prob=0.5)
