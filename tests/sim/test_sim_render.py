import numpy as np
import pytest
from typer.testing import CliRunner

from padhoi.sim.configuration_sim import default_task_config
from padhoi.sim.episode import write_episodes
from padhoi.sim.vec_env import make_vec_env


def _episodes(task: str, frames: int = 8):
    env = make_vec_env(
        task, 1, task_config=default_task_config(task, episode_frames=frames), seed=0, record_episodes=True
    )
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(frames):
        env.step(rng.uniform(-0.3, 0.3, (1, 32)).astype(np.float32))
    return env.sim.pop_episodes()


@pytest.mark.slow
@pytest.mark.parametrize("task", ["carry", "sit", "climb"])
def test_random_rollout_renders_to_mp4(task, tmp_path):
    from padhoi.viz.cli import app

    write_episodes(tmp_path / "roll", _episodes(task))
    out = tmp_path / f"{task}.mp4"
    res = CliRunner().invoke(
        app,
        [
            "episode",
            str(tmp_path / "roll"),
            "--index",
            "0",
            "--out",
            str(out),
            "--width",
            "160",
            "--height",
            "120",
        ],
    )
    assert res.exit_code == 0, res.output
    assert out.stat().st_size > 1000 and "renderer=" in res.output


@pytest.mark.slow
def test_rendered_frame_shows_the_humanoid():
    from padhoi.viz.mujoco_render import render_episode

    frames, backend = render_episode(_episodes("carry", 2)[0], width=160, height=120)
    f = np.asarray(frames[0], float)
    assert f.shape == (120, 160, 3) and f.std() > 5.0  # not a blank image


def test_frame_strip_of_an_episode_frames_the_humanoid_tall(tmp_path):
    """8 frames side by side; the humanoid (non-background pixels in a column band) spans >= 150 px of the 360."""
    import imageio.v2 as imageio

    from padhoi.sim.configuration_sim import SimConfig, default_task_config
    from padhoi.sim.vec_env import make_vec_env
    from padhoi.viz.mujoco_render import gl_backend, render_frame_strip

    if gl_backend() == "matplotlib":
        pytest.skip("no GL backend (EGL/OSMesa) on this machine")
    env = make_vec_env(
        "sit",
        1,
        sim=SimConfig(num_threads=1),
        task_config=default_task_config("sit", episode_frames=6),
        record_episodes=True,
    )
    env.reset()
    for _ in range(6):
        env.step(np.zeros((1, env.sim.num_actions), np.float32))
    ep = env.sim.pop_episodes()[0]
    env.close()
    path, backend = render_frame_strip(ep, tmp_path / "strip.png")
    img = imageio.imread(path)
    assert img.shape == (360, 8 * 300, 3) and backend in ("egl", "osmesa")
    first = img[:, :300].astype(int)
    skin = (np.abs(first - np.array([191, 153, 128])) < 40).all(
        -1
    )  # the humanoid's geom colour (rgba 0.75 0.6 0.5)
    rows = np.flatnonzero(skin.any(1))
    assert rows.size and rows.max() - rows.min() >= 150
