import mujoco
import numpy as np
import pytest
from scipy.optimize import brentq
from sim_fixtures import hold_pose

from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.mjcf import humanoid_mjcf, humanoid_spec
from padhoi.sim.scene import EpisodeLayout, Scene, box_object


def _layout(mass=2.0, obj_pos=(5.0, 0.0, 0.2)):
    return EpisodeLayout(np.zeros(2), 0.0, np.asarray(obj_pos, float), 0.0, np.zeros(3), mass, 0.8)


@pytest.mark.parametrize("knee_dof, n_act", [(3, 32), (1, 28)])
def test_humanoid_model_layout(knee_dof, n_act):
    cfg = SimConfig(knee_dof=knee_dof)
    m = mujoco.MjModel.from_xml_string(humanoid_mjcf(cfg))
    assert m.nu == n_act == humanoid_spec(cfg).num_actions
    assert m.nbody == 16 and 50.0 < m.body_mass[1:].sum() < 70.0
    assert m.opt.timestep == pytest.approx(1 / 120)


def test_stands_still_for_10_seconds_under_zero_offset_pd(sim_cfg):
    sc = Scene(sim_cfg, None, False)
    sc.reset(_layout())
    m, d = sc.model, sc.data
    d.ctrl[:] = sc.spec.actions_to_ctrl(np.zeros(sc.spec.num_actions), sim_cfg.action_scale)
    heights = []
    for _ in range(int(10.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        heights.append(d.qpos[2])
    heights = np.asarray(heights[60:])  # after the initial 9 mm settle onto the floor
    assert heights.max() - heights.min() < 0.02, (heights.min(), heights.max())
    assert abs(heights.mean() - 0.88) < 0.03
    assert np.linalg.norm(d.qpos[:2]) < 0.05  # no drift / toppling
    assert np.abs(d.qvel).max() < 0.05


def test_box_between_palms_is_held_for_2_seconds(sim_cfg):
    width, mass = 0.30, 2.0
    sc = Scene(sim_cfg, box_object((0.3, width, 0.3), mass_kg=mass), False, pin_root=True)
    m, d = sc.model, sc.data
    hands = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("left_hand", "right_hand")]
    half_thick = m.geom_size[hands[0], 1]

    def palm_gap(squeeze):
        sc.reset(_layout(mass), np.concatenate([[0, 0, 0.89, 1, 0, 0, 0], hold_pose(sc.spec, squeeze)]))
        return d.geom_xpos[hands[0], 1] - d.geom_xpos[hands[1], 1] - 2 * half_thick - (width + 0.004)

    s0 = brentq(palm_gap, -15.0, 20.0)  # palm centres 2 mm off the box faces
    palm_gap(s0)
    d.qpos[sc.obj_qpos_adr : sc.obj_qpos_adr + 3] = d.geom_xpos[hands].mean(0)
    mujoco.mj_forward(m, d)
    assert not sc.hand_object_contacts().any()
    d.ctrl[:] = hold_pose(sc.spec, s0 + 8.0)  # closed-loop PD squeezes 8° further
    z0 = d.qpos[sc.obj_qpos_adr + 2]
    touching = []
    for _ in range(int(2.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        touching.append(sc.hand_object_contacts())
    box_z = d.qpos[sc.obj_qpos_adr + 2]
    slip = d.geom_xpos[hands, 2].mean() - box_z
    assert np.mean(touching, 0).min() > 0.95
    assert z0 - box_z < 0.12, f"box fell {z0 - box_z:.3f} m"
    assert abs(slip) < 0.03, f"box slipped {slip:.3f} m relative to the palms"
    assert box_z > 1.0  # still far above the floor


def test_contact_indicators_fire_exactly_when_hand_and_box_touch(sim_cfg):
    sc = Scene(sim_cfg, box_object((0.2, 0.2, 0.2)), False)
    sc.reset(_layout())
    m, d = sc.model, sc.data
    lh = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "left_hand")
    rh = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "right_hand")
    obj_geom = sc.obj_geoms[0]
    palm = d.geom_xpos[lh].copy()
    fromto = np.zeros(6)
    seen = set()
    for dy in np.linspace(-0.02, 0.02, 41):  # box face sweeps through the left palm's outer face
        # box centre outside the left hand (+y side); its -y face at palm_outer + dy... overlap when dy < 0
        d.qpos[sc.obj_qpos_adr : sc.obj_qpos_adr + 3] = palm + np.array(
            [0.0, m.geom_size[lh, 1] + 0.1 + dy, 0.0]
        )
        d.qpos[sc.obj_qpos_adr + 3 : sc.obj_qpos_adr + 7] = [1, 0, 0, 0]
        mujoco.mj_forward(m, d)
        truth = mujoco.mj_geomDistance(m, d, lh, obj_geom, 0.05, fromto) <= 0.0
        flags = sc.hand_object_contacts()
        assert flags[0] == truth, (dy, flags, truth)
        assert not flags[1]
        seen.add(bool(flags[0]))
    assert seen == {True, False}
    # the right hand alone
    d.qpos[sc.obj_qpos_adr : sc.obj_qpos_adr + 3] = d.geom_xpos[rh] + np.array([0.0, -0.1, 0.0])
    mujoco.mj_forward(m, d)
    assert sc.hand_object_contacts().tolist() == [False, True]
