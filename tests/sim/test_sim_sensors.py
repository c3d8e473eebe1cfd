"""The batched env reads its state from MuJoCo sensors: they must equal what MjData holds."""

import mujoco
import numpy as np
import pytest

from padhoi.sim.configuration_sim import SimConfig, default_task_config
from padhoi.sim.observations import (
    amp_features,
    heading_frame,
    humanoid_obs,
    humanoid_obs_and_amp,
    to_heading,
)
from padhoi.sim.scene import EpisodeLayout, Scene, box_object, contact_flags
from padhoi.sim.vec_env import make_vec_env


def _layout(obj_pos=(5.0, 0.0, 0.2)):
    return EpisodeLayout(np.zeros(2), 0.0, np.asarray(obj_pos, float), 0.0, np.zeros(3), 2.0, 0.8)


def test_contact_sensors_match_the_contact_list_scan(sim_cfg):
    """Sensor flags == numpy scan of d.contact (dist <= 0, geom classes) for hands near the box and a fall."""
    sc = Scene(sim_cfg, box_object((0.2, 0.2, 0.2)), False)
    sc.reset(_layout())
    m, d = sc.model, sc.data
    hands = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("left_hand", "right_hand")]
    rng = np.random.default_rng(0)
    seen = np.zeros((2, 3), int)  # [flag False/True] x [left, right, floor]
    qpos0 = d.qpos.copy()
    for k in range(300):  # the box at random offsets around one palm: touching, grazing and apart
        d.qpos[:] = qpos0
        h = hands[k % 2]
        d.qpos[sc.obj_qpos_adr : sc.obj_qpos_adr + 3] = d.geom_xpos[h] + rng.uniform(-0.16, 0.16, 3)
        q = rng.normal(size=4)
        d.qpos[sc.obj_qpos_adr + 3 : sc.obj_qpos_adr + 7] = q / np.linalg.norm(q)
        mujoco.mj_forward(m, d)
        ref = contact_flags(d, sc.geom_class)
        np.testing.assert_array_equal(sc.contact_flags(), ref)
        seen[ref.astype(int), np.arange(3)] += 1
    sc.reset(_layout())
    d.qpos[2] = 0.5  # dropped, tipped over by 60° about x: the body hits the floor
    d.qpos[3:7] = [np.cos(np.pi / 6), np.sin(np.pi / 6), 0.0, 0.0]
    for _ in range(240):
        d.ctrl[:] = sc.spec.default_pose + rng.uniform(-0.5, 0.5, m.nu)
        mujoco.mj_step(m, d)
        ref = contact_flags(d, sc.geom_class)
        np.testing.assert_array_equal(sc.contact_flags(), ref)
        seen[ref.astype(int), np.arange(3)] += 1
    assert (seen > 5).all(), seen  # both outcomes occurred for every flag


def test_batched_state_equals_mjdata_after_each_control_step(sim_cfg):
    """Decoded sensordata == MjData quantities of the current (post mj_step1) state, bit for bit."""
    tc = default_task_config("carry", episode_frames=8)  # includes auto-resets
    env = make_vec_env("carry", 3, sim=sim_cfg, task_config=tc, seed=4)
    env.reset()
    core = env.sim
    rng = np.random.default_rng(1)
    for _ in range(12):
        env.step(rng.uniform(-1, 1, (3, 32)).astype(np.float32))
        st = core.state
        for i, sc in enumerate(core.scenes):
            d = sc.data
            lin = d.cvel[1:16, 3:] + np.cross(d.cvel[1:16, :3], d.xpos[1:16] - d.subtree_com[1])
            o_lin = d.cvel[sc.obj_body, 3:] + np.cross(
                d.cvel[sc.obj_body, :3], d.xpos[sc.obj_body] - d.subtree_com[sc.obj_body]
            )
            np.testing.assert_array_equal(st.body_pos[i], d.xpos[1:16])
            np.testing.assert_array_equal(st.body_quat[i], d.xquat[1:16])
            np.testing.assert_array_equal(st.body_linvel[i], lin)
            np.testing.assert_array_equal(st.body_angvel[i], d.cvel[1:16, :3])
            np.testing.assert_array_equal(st.joint_pos[i], d.qpos[sc.joint_qpos_adr])
            np.testing.assert_array_equal(st.joint_vel[i], d.qvel[sc.joint_dof_adr])
            np.testing.assert_array_equal(st.obj_pos[i], d.xpos[sc.obj_body])
            np.testing.assert_array_equal(st.obj_quat[i], d.xquat[sc.obj_body])
            np.testing.assert_array_equal(st.obj_linvel[i], o_lin)
            np.testing.assert_array_equal(st.obj_angvel[i], d.cvel[sc.obj_body, :3])
            assert st.power[i] == np.abs(d.actuator_force * d.qvel[sc.joint_dof_adr]).sum()
            flags = contact_flags(d, sc.geom_class)
            np.testing.assert_array_equal(st.contacts[i], flags[:2])
            assert st.floor_contact[i] == flags[2]
    env.close()


@pytest.mark.parametrize("fixed", [False, True])
def test_sensors_off_between_control_steps_leave_physics_unchanged(fixed):
    """The env's stepping (sensors only in the last mj_step1) == substeps × mj_step on a sensor-free model."""
    task = "carry" if not fixed else "climb"
    sim = SimConfig(physics_backend="serial")
    env = make_vec_env(task, 2, sim=sim, task_config=default_task_config(task, episode_frames=1000), seed=3)
    env.reset()
    core = env.sim
    refs = []
    for sc in core.scenes:
        ref = Scene(sim, sc.obj, sc.fixed, sensors=False)
        ref.model.body_mass[:] = sc.model.body_mass  # episode randomisation lives in the model
        ref.model.body_inertia[:] = sc.model.body_inertia
        ref.model.body_pos[:] = sc.model.body_pos
        ref.model.body_quat[:] = sc.model.body_quat
        ref.model.geom_friction[:] = sc.model.geom_friction
        ref.data.qpos[:], ref.data.qvel[:], ref.data.ctrl[:] = sc.data.qpos, sc.data.qvel, sc.data.ctrl
        refs.append(ref)
    rng = np.random.default_rng(2)
    for _ in range(10):
        a = rng.uniform(-1, 1, (2, 32))
        env.step(a)
        ctrl = core.spec.actions_to_ctrl(np.clip(a, -1, 1), sim.action_scale)
        for i, ref in enumerate(refs):
            ref.data.ctrl[:] = ctrl[i]
            for _ in range(sim.substeps):
                mujoco.mj_step(ref.model, ref.data)
            np.testing.assert_array_equal(core.scenes[i].data.qpos, ref.data.qpos)
            np.testing.assert_array_equal(core.scenes[i].data.qvel, ref.data.qvel)
    assert core.scenes[0].model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SENSOR == 0  # left enabled
    env.close()


def test_joint_obs_and_amp_equal_the_separate_features():
    rng = np.random.default_rng(0)
    n = 5
    q = rng.normal(size=(n, 15, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    args = (
        rng.normal(size=(n, 15, 3)),
        q,
        rng.normal(size=(n, 15, 3)),
        rng.normal(size=(n, 15, 3)),
        rng.normal(size=(n, 32)),
        rng.normal(size=(n, 32)),
    )
    obs, amp = humanoid_obs_and_amp(*args)
    np.testing.assert_array_equal(obs, humanoid_obs(*args[:4]))
    np.testing.assert_array_equal(amp, amp_features(*args))
    # the env passes the state's cached rotations (computed once per step): same bits
    from padhoi.sim.observations import BatchState

    z = np.zeros((n, 3))
    st = BatchState(
        args[0],
        q,
        args[2],
        args[3],
        args[4],
        args[5],
        z,
        np.tile([1.0, 0, 0, 0], (n, 1)),
        z,
        z,
        np.zeros((n, 2), bool),
        np.zeros(n, bool),
        np.zeros(n),
    )
    obs_c, amp_c = humanoid_obs_and_amp(*args, st.body_rotmat, st.heading_inv)
    np.testing.assert_array_equal(obs_c, obs)
    np.testing.assert_array_equal(amp_c, amp)
    np.testing.assert_array_equal(st.heading_inv, heading_frame(q[:, 0]))


def test_to_heading_equals_the_einsum_definition():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(9, 4))
    h = heading_frame(q / np.linalg.norm(q, axis=-1, keepdims=True))
    for shape in ((9, 3), (9, 15, 3), (9, 2, 4, 3)):
        v = rng.normal(size=shape)
        ref = np.einsum("nij,nkj->nki", h, v.reshape(9, -1, 3)).reshape(shape)
        np.testing.assert_array_equal(to_heading(h, v), ref)
