import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from padhoi.sim.configuration_sim import SimConfig, default_task_config
from padhoi.sim.episode import read_episodes, write_episodes
from padhoi.sim.observations import BatchState, humanoid_obs_dim
from padhoi.sim.tasks import get_task
from padhoi.sim.tasks.base import TaskContext
from padhoi.sim.vec_env import make_env, make_vec_env


@pytest.mark.parametrize("task", ["carry", "sit", "climb"])
def test_random_policy_rollout_runs(task, sim_cfg):
    env = make_vec_env(task, 3, sim=sim_cfg, seed=1)
    obs = env.reset()
    assert (
        obs.shape
        == (3, humanoid_obs_dim() + get_task(task).task_obs_dim)
        == (3, env.observation_space.shape[0])
    )
    rng = np.random.default_rng(0)
    for _ in range(40):
        obs, rew, done, infos = env.step(
            rng.uniform(-1, 1, (3, env.action_space.shape[0])).astype(np.float32)
        )
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        assert infos[0]["amp_obs"].shape == (env.amp_obs_dim,)
        assert 0.0 <= infos[0]["task_reward"] <= 1.0
    env.close()


def test_auto_reset_semantics(sim_cfg):
    tc = default_task_config("carry", episode_frames=4)
    env = make_vec_env("carry", 2, sim=sim_cfg, task_config=tc, seed=3)
    env.reset()
    zero = np.zeros((2, env.action_space.shape[0]), np.float32)
    for t in range(4):
        obs, rew, done, infos = env.step(zero)
        if t < 3:
            assert not done.any()
    assert done.all()
    for i in range(2):
        info = infos[i]
        assert info["TimeLimit.truncated"] is True and info["episode"]["l"] == 4
        assert info["terminal_observation"].shape == obs[i].shape
        assert not np.allclose(info["terminal_observation"], obs[i])  # obs is the new episode's first frame
    assert (env.sim.frame == 0).all()
    np.testing.assert_allclose(obs, env.sim.observe(env.sim.gather()), atol=1e-6)


def test_fall_terminates_without_truncation(sim_cfg):
    env = make_vec_env(
        "sit", 1, sim=sim_cfg, task_config=default_task_config("sit", episode_frames=400), seed=0
    )
    env.reset()
    # lay the humanoid on the floor: the torso touches the floor -> fall after the grace frames
    d = env.sim.scenes[0].data
    d.qpos[2] = 0.15
    d.qpos[3:7] = [np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0]
    import mujoco

    mujoco.mj_forward(env.sim.scenes[0].model, d)
    for _ in range(10):
        _, _, done, infos = env.step(np.zeros((1, env.action_space.shape[0]), np.float32))
        if done[0]:
            break
    assert done[0] and infos[0]["fell"] and not infos[0]["TimeLimit.truncated"]


def test_determinism_per_seed(sim_cfg):
    def run(seed):
        env = make_vec_env("carry", 2, sim=sim_cfg, seed=seed)
        out = [env.reset()]
        rng = np.random.default_rng(7)
        for _ in range(15):
            out.append(env.step(rng.uniform(-1, 1, (2, 32)).astype(np.float32))[0])
        env.close()
        return np.stack(out)

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_serial_and_threaded_physics_agree():
    outs = []
    for backend in ("serial", "threads"):
        env = make_vec_env("carry", 4, sim=SimConfig(physics_backend=backend, num_threads=2), seed=2)
        o = [env.reset()]
        for _ in range(10):
            o.append(env.step(np.full((4, 32), 0.3, np.float32))[0])
        outs.append(np.stack(o))
    np.testing.assert_array_equal(outs[0], outs[1])


def test_recorded_episodes_roundtrip(tmp_path, sim_cfg):
    tc = default_task_config("carry", episode_frames=6)
    env = make_vec_env("carry", 2, sim=sim_cfg, task_config=tc, seed=4, record_episodes=True)
    env.reset()
    goals = env.sim.goal.copy()
    for _ in range(6):
        env.step(np.zeros((2, 32), np.float32))
    eps = env.sim.pop_episodes()
    assert len(eps) == 2 and all(e.num_frames == 6 for e in eps)
    # each record keeps its own episode's goal (was a view that the auto-reset overwrote with the next episode's)
    np.testing.assert_array_equal(np.stack([e.goal for e in eps]), goals)
    assert not np.array_equal(env.sim.goal, goals)
    assert eps[0].object_params["mass_kg"] > 0 and eps[0].text
    write_episodes(tmp_path, eps)
    back = read_episodes(tmp_path)
    np.testing.assert_allclose(back[1].body_pos, eps[1].body_pos)


def test_reference_state_initialisation_hook(sim_cfg):
    env = make_vec_env("carry", 1, sim=sim_cfg, seed=0)
    q = np.zeros(39)
    q[2], q[3] = 0.95, 1.0
    q[7 + 0] = 0.3  # torso_y
    env.set_reset_state_fn(lambda rng: (q, np.zeros(38)), rsi_prob=1.0)
    env.reset()
    sc = env.sim.scenes[0]
    assert sc.data.qpos[sc.joint_qpos_adr][0] == pytest.approx(0.3)


def test_gymnasium_single_env():
    env = make_env("climb")
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=1)
    obs2, r, term, trunc, info = env.step(env.action_space.sample())
    assert obs2.shape == env.observation_space.shape and "amp_obs" in info


def _state(n, root, box, hands, obj_vel=None):
    bp = np.zeros((n, 15, 3))
    bp[:, :] = root[:, None]
    bp[:, [5, 8]] = hands
    bp[:, 2, 2] = 1.5
    q = np.tile([1.0, 0, 0, 0], (n, 15, 1))
    z = np.zeros((n, 15, 3))
    return BatchState(
        bp,
        q,
        z,
        z,
        np.zeros((n, 32)),
        np.zeros((n, 32)),
        box,
        np.tile([1.0, 0, 0, 0], (n, 1)),
        np.zeros((n, 3)) if obj_vel is None else obj_vel,
        np.zeros((n, 3)),
        np.zeros((n, 2), bool),
        np.zeros(n, bool),
        np.zeros(n),
    )


def test_carry_reward_and_success_by_phase():
    task = get_task("carry")
    goal = np.array([[2.0, 0.0, 0.15]] * 3)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 0.15
    # env 2 carried its box to the goal (lifted earlier this episode)
    ctx = TaskContext(
        goal,
        np.full((3, 3), 0.3),
        np.tile(corners, (3, 1, 1)),
        np.full(3, 0.3),
        np.array([False, False, True]),
    )
    root = np.array([[-3.0, 0, 0.9], [0.0, 0, 0.9], [2.0, -0.4, 0.9]])
    box = np.array([[0.0, 0, 0.15], [0.0, 0, 0.5], [2.0, 0, 0.15]])
    hands = box[:, None] + np.array([[0, 0.16, 0], [0, -0.16, 0]])
    r, terms = task.reward(_state(3, root, box, hands), ctx)
    assert r.shape == (3,) and (r >= 0).all() and (r <= 1).all()
    assert terms["lift"][1] == 1.0 and terms["lift"][0] < 1.0
    assert terms["put_down"][2] == pytest.approx(1.0) and terms["put_down"][0] == 0.0
    assert r[0] < r[1] < r[2]
    np.testing.assert_array_equal(task.success(_state(3, root, box, hands), ctx), [False, False, True])


def test_diverged_physics_ends_the_episode_as_a_failure(sim_cfg, tmp_path):
    """A NaN state (MuJoCo resets such data silently) must end the episode, never pass as motion."""
    env = make_vec_env("carry", 2, sim=sim_cfg, seed=0, record_episodes=True)
    env.reset()
    env.sim.scenes[1].data.qvel[0] = np.nan  # env 1 diverges on the next step
    _, _, done, infos = env.step(np.zeros((2, env.action_space.shape[0]), np.float32))
    assert not done[0] and not infos[0]["unstable"]
    assert done[1] and infos[1]["unstable"] and infos[1]["fell"] and not infos[1]["TimeLimit.truncated"]
    # the reset env is healthy again and its stored episode is marked as a fall
    _, _, done, infos = env.step(np.zeros((2, env.action_space.shape[0]), np.float32))
    assert not infos[1]["unstable"]
    eps = env.sim.pop_episodes()
    assert len(eps) == 1 and eps[0].fell and not eps[0].success
    write_episodes(tmp_path / "eps", eps)
    mode = next((tmp_path / "eps").glob("chunk_*.npz")).stat().st_mode & 0o777
    assert mode & 0o044, f"episode chunks must be readable by others, got {oct(mode)}"


def test_success_stop_is_a_truncation_so_ppo_bootstraps(sim_cfg):
    """terminate_on_success ends the episode at success as a *truncation*: a terminal there would make
    success worth less than hovering next to the goal (the agent loses every later reward)."""
    import mujoco

    tc = default_task_config("climb", terminate_on_success=True)
    env = make_vec_env("climb", 1, sim=sim_cfg, task_config=tc, seed=0)
    env.reset()
    sim = env.sim
    d = sim.scenes[0].data
    d.qpos[:3] = sim.goal[0] + np.array([0.0, 0.0, 0.01])  # stand on the platform at the target
    d.qvel[:] = 0.0
    mujoco.mj_forward(sim.scenes[0].model, d)
    sim.state = sim.gather()
    _, _, done, infos = env.step(np.zeros((1, env.action_space.shape[0]), np.float32))
    assert done[0] and infos[0]["success"] and not infos[0]["fell"]
    assert infos[0]["TimeLimit.truncated"] is True and infos[0]["episode"]["success"]
    assert infos[0]["episode"]["success_frames"] == 1 and infos[0]["episode"]["success_at_end"]


def test_a_pass_through_the_goal_is_a_success_but_not_at_the_end(sim_cfg):
    import mujoco

    env = make_vec_env(
        "climb", 1, sim=sim_cfg, task_config=default_task_config("climb", episode_frames=3), seed=0
    )
    env.reset()
    sim = env.sim
    m, d = sim.scenes[0].model, sim.scenes[0].data
    d.qpos[:3] = sim.goal[0] + np.array([0.0, 0.0, 0.01])  # on the platform at the target
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    sim.state = sim.gather()
    a = np.zeros((1, env.action_space.shape[0]), np.float32)
    _, _, done, infos = env.step(a)
    assert not done[0] and infos[0]["success"]
    d.qpos[:2] += 2.0  # carried 2 m away from the target, off the platform
    mujoco.mj_forward(m, d)
    for _ in range(2):
        _, _, done, infos = env.step(a)
    ep = infos[0]["episode"]
    assert done[0] and ep["success"] and not ep["success_at_end"] and 1 <= ep["success_frames"] < 3


def test_precompile_scenes_fills_every_env_object_pair_once():
    from padhoi.sim.vec_env import make_vec_env

    env = make_vec_env("carry", 2, seed=0)
    core = env.sim
    n_obj = len(core.objects)
    already = sum(len(c) for c in core._scene_cache)  # the layout probe compiled env 0's first object
    assert 1 <= already < 2 * n_obj
    assert core.precompile_scenes() == 2 * n_obj - already
    assert all(len(c) == n_obj for c in core._scene_cache)
    assert core.precompile_scenes() == 0  # already there
    env.close()


def test_blown_up_object_contact_ends_the_episode_as_a_failure(sim_cfg):
    """A box shot away at contact-explosion speed (no MuJoCo warning is raised) is unstable physics, not a throw."""
    from padhoi.sim.vec_env import MAX_OBJECT_SPEED_MPS

    env = make_vec_env("carry", 2, sim=sim_cfg, seed=0)
    env.reset()
    sc = env.sim.scenes[1]
    sc.data.qvel[sc.obj_dof_adr + 2] = 4 * MAX_OBJECT_SPEED_MPS  # env 1's box flies up
    _, _, done, infos = env.step(np.zeros((2, env.action_space.shape[0]), np.float32))
    assert not done[0] and not infos[0]["unstable"]
    assert done[1] and infos[1]["unstable"] and infos[1]["fell"] and not infos[1]["TimeLimit.truncated"]
