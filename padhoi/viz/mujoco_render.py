"""Headless MuJoCo rendering of simulator episodes and reference playback (shadows off).

Backend choice: ``padhoi/__init__.py`` sets ``MUJOCO_GL=egl`` before MuJoCo is first imported (unless the
caller set it); if EGL fails we retry ``osmesa``; if no GL works the matplotlib stick figure of
``padhoi.viz.skeleton`` is used. Every function returns the backend that ran ("egl", "osmesa",
"matplotlib"). Needs Debian ``libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0`` (EGL) or ``libosmesa6``.

Episodes store body poses, not qpos: frames are drawn by writing each geom's world pose
(body pose ∘ geom offset) straight into ``MjData`` and calling ``update_scene`` (no physics).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from padhoi.geometry.rotations import quat_mul, quat_rotate, quat_to_matrix

_GL_OK: dict[str, bool] = {}


def _probe(backend: str) -> bool:
    """Can a MuJoCo renderer be created with ``backend``? (probed in a subprocess, cached)."""
    if backend not in _GL_OK:
        code = (
            "import mujoco;m=mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\".1\"/></worldbody></mujoco>');"
            "r=mujoco.Renderer(m,16,16);d=mujoco.MjData(m);mujoco.mj_forward(m,d);r.update_scene(d);r.render()"
        )
        env = {**os.environ, "MUJOCO_GL": backend}
        try:
            ok = (
                subprocess.run(
                    [sys.executable, "-c", code], env=env, capture_output=True, timeout=60
                ).returncode
                == 0
            )
        except (OSError, subprocess.TimeoutExpired):
            ok = False
        _GL_OK[backend] = ok
    return _GL_OK[backend]


def gl_backend() -> str:
    """The GL backend this process uses ("egl"/"osmesa"), or "matplotlib" when none works."""
    current = os.environ.get("MUJOCO_GL", "egl")
    if "mujoco" in sys.modules:  # the backend is fixed once mujoco is imported
        return current if _probe(current) else "matplotlib"
    for b in (current, "egl", "osmesa"):
        if _probe(b):
            os.environ["MUJOCO_GL"] = b
            return b
    return "matplotlib"


def _camera(lookat: np.ndarray, distance: float, azimuth: float, elevation: float):
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


def _scene_for_episode(episode, sim=None):
    from padhoi.sim.configuration_sim import SimConfig
    from padhoi.sim.scene import SceneObject, compile_scene_model
    from padhoi.sim.tasks import get_task

    params = dict(episode.object_params or {})
    obj = None
    if params.get("primitives"):
        obj = SceneObject(
            str(params.get("object_id", episode.object_id)),
            str(params.get("family", "box")),
            params["primitives"],
            np.asarray(params["extents"]),
            float(params.get("mass_kg", 1.0)),
            float(params.get("friction", 0.8)),
        )
    return compile_scene_model(
        sim or SimConfig(), obj, bool(params.get("fixed", get_task(episode.task).fixed_object))
    )


def render_episode(
    episode,
    width: int = 480,
    height: int = 360,
    stride: int = 1,
    max_frames: int | None = None,
    distance: float = 4.5,
    azimuth: float = 135.0,
    elevation: float = -20.0,
    sim=None,
    frames: np.ndarray | None = None,
    follow_pelvis: bool = False,
) -> tuple[list[np.ndarray], str]:
    """Frames ``(H, W, 3)`` uint8 of an ``EpisodeRecord`` (camera follows the pelvis/object midpoint, or the pelvis
    with ``follow_pelvis``); ``frames``: render exactly these frame indices instead of every ``stride``-th."""
    idx = np.arange(0, episode.num_frames, max(1, stride))
    if max_frames is not None:
        idx = idx[:max_frames]
    if frames is not None:
        idx = np.clip(np.asarray(frames, int), 0, episode.num_frames - 1)
    backend = gl_backend()
    if backend == "matplotlib":
        from padhoi.viz.skeleton import render_skeleton_frames

        he = np.asarray((episode.object_params or {}).get("extents", [0.4, 0.4, 0.4])) / 2
        frames = render_skeleton_frames(
            episode.body_pos[idx],
            "humanoid15",
            episode.obj_pos[idx],
            episode.obj_quat[idx],
            he,
            episode.contacts[idx],
            title=episode.task,
            size_px=max(width, height),
        )
        return frames, backend
    import mujoco

    model = _scene_for_episode(episode, sim)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    obj_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    gbody = model.geom_bodyid
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        opt = mujoco.MjvOption()
        for t in idx:
            bpos = np.zeros((model.nbody, 3))
            bquat = np.tile([1.0, 0, 0, 0], (model.nbody, 1))
            bpos[1:16], bquat[1:16] = episode.body_pos[t], episode.body_quat[t]
            if obj_body >= 0:
                bpos[obj_body], bquat[obj_body] = episode.obj_pos[t], episode.obj_quat[t]
            moving = gbody > 0
            gq = quat_mul(bquat[gbody[moving]], model.geom_quat[moving])
            data.geom_xpos[moving] = bpos[gbody[moving]] + quat_rotate(
                bquat[gbody[moving]], model.geom_pos[moving]
            )
            data.geom_xmat[moving] = quat_to_matrix(gq).reshape(-1, 9)
            data.xpos[:] = bpos
            data.xquat[:] = bquat
            look = (
                episode.body_pos[t, 0].copy()
                if follow_pelvis
                else 0.5 * (episode.body_pos[t, 0] + episode.obj_pos[t])
            )
            look[2] = 0.8
            renderer.update_scene(data, _camera(look, distance, azimuth, elevation), opt)
            frames.append(renderer.render().copy())
    return frames, backend


def render_qpos(
    model,
    qpos: np.ndarray,
    width: int = 480,
    height: int = 360,
    distance: float = 3.5,
    azimuth: float = 135.0,
    elevation: float = -15.0,
) -> tuple[list[np.ndarray], str]:
    """Frames of a qpos sequence ``(T, nq)`` played kinematically (``mj_kinematics``), camera on the pelvis."""
    if gl_backend() == "matplotlib":
        raise RuntimeError(
            "no GL backend (EGL/OSMesa) works here; install libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"
        )
    import mujoco

    data = mujoco.MjData(model)
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for q in np.asarray(qpos):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            look = data.xpos[1].copy()
            look[2] = 0.8
            renderer.update_scene(data, _camera(look, distance, azimuth, elevation))
            frames.append(renderer.render().copy())
    return frames, os.environ.get("MUJOCO_GL", "egl")


STRIP_FRAMES = 8
STRIP_SIZE = (360, 300)  # px (height, width) per frame: a 1.7 m humanoid at STRIP_DISTANCE is ≈ 240 px tall
STRIP_DISTANCE = 3.0  # m, camera distance of strip frames


def render_frame_strip(
    episode,
    path,
    n: int = STRIP_FRAMES,
    size: tuple[int, int] = STRIP_SIZE,
    distance: float = STRIP_DISTANCE,
    sim=None,
) -> tuple[Path, str]:
    """A PNG of ``n`` evenly spaced frames of ``episode`` side by side (first and last included), framed close enough
    that the humanoid stands ≥ 150 px tall, seen from its side as it stands at the last frame (the pose the episode
    ends in: seated, on top, setting down), so a person can look without a player. Returns (path, backend)."""
    from padhoi.geometry.rotations import heading_angle
    from padhoi.viz.video import write_strip

    idx = np.linspace(0, episode.num_frames - 1, n).round().astype(int)
    side = float(np.degrees(heading_angle(np.asarray(episode.body_quat[-1, 0], float)))) + 90.0
    frames, backend = render_episode(
        episode,
        width=size[1],
        height=size[0],
        distance=distance,
        sim=sim,
        frames=idx,
        follow_pelvis=True,
        azimuth=side,
    )
    return write_strip(frames, path), backend


__all__ = ["STRIP_FRAMES", "render_episode", "render_frame_strip", "render_qpos", "gl_backend"]
