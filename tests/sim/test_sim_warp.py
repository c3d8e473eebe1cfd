"""The MuJoCo Warp physics backend against the CPU path, on Warp's CPU device (runs in CI, never skipped).

Two ``BatchedHOISim`` of a task, same seed and objects, one stepping N ``MjData`` (``physics_backend="serial"``),
one stepping the N worlds of one padded MuJoCo Warp model (``"warp"``): from the same reset states, the same
random actions for ``STEPS`` control steps must give the same bodies, contacts, observations and rewards.
Tolerances: Warp computes in float32, the CPU path in float64; measured on these scenes the bodies agree to
~1e-5 m after 12 control steps (0.4 s), so ``BODY_TOL_M`` = 1e-4 m leaves margin while catching a wrong
contact set (Warp's default box-box collider gave 2 mm after 4 steps; ``warp_physics`` selects the primitive one).
The sit set mixes chairs of 6 boxes with a 1-box stool, so world slots are padded.
The first run on a machine compiles Warp's kernels (~1 min on one core; cached under ~/.cache/warp).
"""

from __future__ import annotations

import numpy as np
import pytest

from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.scene import box_object
from padhoi.sim.tasks import fallback_objects
from padhoi.sim.vec_env import BatchedHOISim

STEPS = 10
N_ENVS = 5
BODY_TOL_M = 1e-4
OBJECT_TOL_M = (
    5e-4  # a free box resting on the floor settles into its soft contact within ~0.1 mm of the CPU's
)
OBS_TOL = 1e-2  # velocities (rad/s, m/s) carry the float32 noise of the contact solve
REWARD_TOL = 1e-5


def _objects(task: str):
    objs = fallback_objects(task)[:3]
    if task == "sit":  # a 1-primitive object beside the 6-primitive chairs: padded object slots
        objs.append(box_object((0.5, 0.5, 0.45), object_id="stool", family="chair"))
    return objs


def _pair(task: str, seed: int = 3) -> tuple[BatchedHOISim, BatchedHOISim]:
    objs = _objects(task)
    cpu = BatchedHOISim(task, N_ENVS, objects=objs, sim=SimConfig(physics_backend="serial"), seed=seed)
    gpu_path = BatchedHOISim(
        task, N_ENVS, objects=objs, sim=SimConfig(physics_backend="warp", warp_device="cpu"), seed=seed
    )
    return cpu, gpu_path


def _assert_same_step(cpu: BatchedHOISim, warp: BatchedHOISim, out_cpu, out_warp) -> None:
    (o1, r1, d1, _), (o2, r2, d2, _) = out_cpu, out_warp
    np.testing.assert_allclose(warp.state.body_pos, cpu.state.body_pos, atol=BODY_TOL_M)
    np.testing.assert_allclose(warp.state.obj_pos, cpu.state.obj_pos, atol=OBJECT_TOL_M)
    np.testing.assert_array_equal(warp.state.contacts, cpu.state.contacts)
    np.testing.assert_array_equal(warp.state.floor_contact, cpu.state.floor_contact)
    np.testing.assert_allclose(o2, o1, atol=OBS_TOL)
    np.testing.assert_allclose(r2, r1, atol=REWARD_TOL)
    np.testing.assert_array_equal(d2, d1)


@pytest.mark.parametrize("task", ["sit", "climb", "carry"])
def test_warp_steps_like_mujoco(task):
    cpu, warp = _pair(task)
    np.testing.assert_array_equal(warp.reset(), cpu.reset())  # resets are CPU scenes on both
    rng = np.random.default_rng(0)
    touched = np.zeros(N_ENVS, bool)
    for _ in range(STEPS):
        a = rng.uniform(-0.5, 0.5, (N_ENVS, cpu.num_actions))
        _assert_same_step(cpu, warp, cpu.step(a), warp.step(a))
        # the same contacts, pair by pair count: MuJoCo's list of each scene vs Warp's per-world count
        ncon = np.array([s.data.ncon for s in cpu.scenes])
        np.testing.assert_array_equal(warp._warp.contact_counts(), ncon)
        touched |= ncon > 0
    assert touched.all(), (
        "every world must have made contact (feet on the floor) for the contact check to bite"
    )
    # the bodies moved: the comparison is of motion, not of two resting states
    assert (np.linalg.norm(cpu.state.body_linvel, axis=-1) > 0.05).any()


def test_warp_world_reloads_after_a_reset():
    """A world reset mid-run (new object and start) is loaded into the batch; the others keep stepping."""
    cpu, warp = _pair("sit", seed=11)
    cpu.reset(), warp.reset()
    rng = np.random.default_rng(1)
    for step in range(8):
        if step == 4:
            for env in (cpu, warp):
                env.reset_env(2)
                env.state = env.gather()
        a = rng.uniform(-0.5, 0.5, (N_ENVS, cpu.num_actions))
        _assert_same_step(cpu, warp, cpu.step(a), warp.step(a))
    assert cpu.episode_seed[2] == warp.episode_seed[2]


def test_warp_batches_what_the_objects_change():
    """Per-world fields hold each world's object (padded slots: 1e-4 m boxes) and its episode's mass and friction."""
    from padhoi.sim.warp_physics import PAD_HALF_EXTENT_M

    _, warp = _pair("sit")
    warp.reset()
    phys = warp._warp
    assert {"geom_size", "geom_pos", "geom_aabb", "body_mass", "geom_friction", "body_pos"} <= set(
        phys.fields
    )
    assert phys.slots == 6
    sizes, masses = phys.model.geom_size.numpy(), phys.model.body_mass.numpy()
    friction = phys.model.geom_friction.numpy()
    g0, kinds = phys.object_geom0, set()
    for i, scene in enumerate(warp.scenes):
        k = len(scene.obj.primitives)
        kinds.add(k)
        np.testing.assert_allclose(sizes[i, g0 : g0 + k], scene.model.geom_size[g0:], rtol=1e-6)
        np.testing.assert_allclose(sizes[i, g0 + k :], PAD_HALF_EXTENT_M)
        np.testing.assert_allclose(masses[i], scene.model.body_mass, rtol=1e-6)
        np.testing.assert_allclose(friction[i, g0 : g0 + k], scene.model.geom_friction[g0:], rtol=1e-6)
    assert kinds == {1, 6}, "the seed must draw both the stool and a chair"


def test_training_on_warp_resumes_on_the_cpu_backend(tmp_path):
    """``ExpertTrainer`` with the Warp backend writes the checkpoint format the CPU trainer resumes from."""
    import json

    from tiny_configs import synthetic_reference, tiny_train_config

    from padhoi.rl.train import ExpertTrainer

    ref = synthetic_reference()
    cfg = tiny_train_config()
    on_warp = ExpertTrainer(
        "sit", cfg, tmp_path, sim=SimConfig(physics_backend="warp", warp_device="cpu"), reference=ref
    )
    assert on_warp.train(64)["samples"] == 64
    on_warp.close()
    state = json.loads((tmp_path / "sit" / "latest" / "state.json").read_text())
    assert state["physics_backend"] == "warp" and state["samples"] == 64
    on_cpu = ExpertTrainer("sit", cfg, tmp_path, reference=ref)
    assert on_cpu.resumed and on_cpu.samples == 64
    assert on_cpu.train(128)["samples"] == 128
    on_cpu.close()
    assert (
        json.loads((tmp_path / "sit" / "latest" / "state.json").read_text())["physics_backend"] == "threads"
    )
