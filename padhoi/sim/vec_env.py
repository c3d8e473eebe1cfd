"""Batched HOI environment: N MuJoCo scenes stepped by a thread pool, numpy-vectorised obs/reward.

``BatchedHOISim`` is the engine (no RL library); ``HOIVecEnv`` is its stable-baselines3 ``VecEnv``
face (auto-reset, ``terminal_observation`` / ``TimeLimit.truncated`` in infos) and ``HOIEnv`` a thin
``gymnasium.Env`` for one scene. Create them with :func:`make_vec_env` / :func:`make_env`.

Physics: each control step writes PD targets into ``ctrl`` and runs ``substeps`` physics steps per
scene as ``mj_step2 → (substeps-1)×mj_step → mj_step1`` (bit-identical to ``substeps×mj_step``),
so positions, velocities and contacts read afterwards belong to the *current* state at no extra
cost. Everything the env reads (body poses/velocities, joints, object pose and velocity, hand–object
and body–floor contacts) is a MuJoCo POS/VEL-stage sensor (``scene.state_sensor_xml``), evaluated
only in the final ``mj_step1`` (sensors are disabled for the other substeps, which leaves physics
bit-identical). Per env and step the Python work is one ``ctrl`` write, the five MuJoCo calls (GIL
released) and two row copies (``sensordata``, ``actuator_force``) into an (N, nsensordata + A)
batch buffer; the decoding is vectorised over the batch (:meth:`BatchedHOISim.gather`). The main
thread steps the first chunk of scenes itself while ``num_threads - 1`` pool threads step the others. ``mujoco.rollout`` needs one size signature
across the batch (per-object scenes may differ) and its sensordata belong to the state *before*
each step's integration, so reading the current state would cost an extra ``mj_step1`` per env; it
measured no faster than this pool (BENCHMARKS.md) and is only a benchmark reference.

Per step ``infos[i]`` holds ``amp_obs`` (this frame's AMP features, see ``observations.py``),
``task_reward``, ``power``, ``success``, ``fell``, ``contacts`` ([left, right]) and, at episode end,
``terminal_observation``, ``terminal_amp_obs``, ``TimeLimit.truncated``, ``episode`` ({r, l, success}).
``last_amp_obs`` (N, D) holds the AMP features of the current frames for fast batched access.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from padhoi.geometry.rotations import heading_angle, quat_rotate, yaw_quat
from padhoi.sim.configuration_sim import SimConfig, TaskConfig, default_task_config
from padhoi.sim.episode import EpisodeRecord
from padhoi.sim.observations import (
    BatchState,
    amp_features,
    amp_obs_dim,
    humanoid_obs,
    humanoid_obs_and_amp,
    humanoid_obs_dim,
)
from padhoi.sim.scene import DIVERGENCE_WARNINGS, Scene, SceneObject, sample_layout
from padhoi.sim.tasks import Task, TaskContext, fallback_objects, get_task
from padhoi.sim.tracking import TrackingState

ResetStateFn = Callable[[np.random.Generator], Any]
"""``fn(rng) -> (qpos (7+A,), qvel (6+A,))`` humanoid state for reference-state initialisation, or an
``InteractionState`` (``padhoi.sim.rsi_state``) that also names the object and its pose (object-aware RSI)."""

# an object faster than this is a contact blow-up, not motion (measured: a box squeezed between both hands shot from
# 4 to 316 m/s in two frames, with no MuJoCo divergence warning); such an episode ends as a failure like diverged physics
MAX_OBJECT_SPEED_MPS = 15.0
_LIFTED_M = (
    0.05  # RSI figure: object centre this far above its resting height (extents_z / 2) counts as lifted, m
)

_NB = 15


def _as_scene_objects(objects: Any, task: Task) -> list[SceneObject]:
    if objects is None:
        return fallback_objects(task.name)
    if isinstance(objects, (str, os.PathLike)):
        from padhoi.objects import load_library  # objects stage API (ARCHITECTURE.md)

        lib = load_library(objects)
        items = [lib[i] for i in lib.ids]
        chosen = [a for a in items if getattr(a, "family", None) in task.object_families] or items
        return [SceneObject.from_asset(a) for a in chosen]
    out = [o if isinstance(o, SceneObject) else SceneObject.from_asset(o) for o in objects]
    if not out:
        raise ValueError("objects is empty; pass at least one object (or None for the built-in fallback set)")
    return out


_BADQPOS, _BADQVEL, _BADQACC = DIVERGENCE_WARNINGS  # read in the hot path from each env's cached counters
_DSBL_SENSOR = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


class BatchedHOISim:
    """N envs of one task; each env draws an object per episode from ``objects``."""

    def __init__(
        self,
        task: str | Task,
        n_envs: int,
        objects: Sequence[Any] | str | None = None,
        sim: SimConfig | None = None,
        task_config: TaskConfig | None = None,
        seed: int = 0,
        reset_state_fn: ResetStateFn | None = None,
        record_episodes: bool = False,
    ) -> None:
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        self.task = get_task(task) if isinstance(task, str) else task
        self.sim = sim or SimConfig()
        self.task_cfg = task_config or default_task_config(self.task.name)
        # curriculum replay (padhoi.rl CurriculumStage.replay): earlier stages' scene configs, drawn at reset
        self.replay_cfgs: list[TaskConfig] = []
        self.replay_prob = 0.0
        if self.task_cfg.task != self.task.name:
            raise ValueError(
                f"task_config.task={self.task_cfg.task!r} does not match task {self.task.name!r}"
            )
        self.objects = _as_scene_objects(objects, self.task)
        self._obj_ids = {o.object_id: j for j, o in enumerate(self.objects)}  # object-aware RSI picks by id
        self._top_heights = np.array([o.top_height() for o in self.objects])  # (K,) m, height curriculum
        self.n = n_envs
        self.reset_state_fn = reset_state_fn
        self.record_episodes = record_episodes
        self.completed_episodes: list[EpisodeRecord] = []
        self._scene_cache: list[dict[int, Scene]] = [{} for _ in range(n_envs)]
        self.scenes: list[Scene] = [None] * n_envs  # type: ignore[list-item]
        self.obj_index = np.zeros(n_envs, int)
        self.rsi_object = np.zeros(n_envs, bool)  # episode started from an object-aware RSI state
        self.rsi_lift_frames = np.zeros(n_envs, int)  # frames with the object lifted (_LIFTED_M)
        self.obj_was_lifted = np.zeros(
            n_envs, bool
        )  # the object was off the floor earlier in this episode (drops)
        self.obj_hand_lifted = np.zeros(n_envs, bool)  # ... lifted >= 0.1 m with a hand on it (strict carry)
        self.strict_run = np.zeros(
            n_envs, int
        )  # frames in a row meeting the task's strict condition, up to now
        self.strict_best = np.zeros(n_envs, int)  # longest such run this episode
        self.tracking = TrackingState(n_envs)  # the clip each env's episode started from (tracking reward)
        # object id -> the RSI start (frame 0 of its first clip) that TaskConfig.tracking_trigger_m starts tracking at
        self.tracking_triggers: dict[str, Any] = {}
        self.seed(seed)
        probe = self._get_scene(0, 0)
        if probe.sensors is None:
            raise RuntimeError(
                "scene compiled without state sensors; the batched env reads everything from sensordata"
            )
        self.layout = probe.sensors
        self.spec = probe.spec
        self.num_actions = self.spec.num_actions
        self.obs_dim = humanoid_obs_dim(_NB) + self.task.task_obs_dim
        self.amp_dim = amp_obs_dim(self.num_actions)
        a = self.num_actions
        self.goal = np.zeros((n_envs, 3))
        self.extents = np.zeros((n_envs, 3))
        self.corners = np.zeros((n_envs, 8, 3))
        self.seat_box = np.zeros((n_envs, 2, 3))  # object-frame seat AABB (strict sit)
        self.top_height = np.zeros(n_envs)
        self.frame = np.zeros(n_envs, int)
        self.ep_return = np.zeros(n_envs)
        self.ep_success = np.zeros(n_envs, bool)  # success at any frame of the episode (the success flag)
        self.success_frames = np.zeros(
            n_envs, int
        )  # frames at success (with success on the last frame: pass vs stay)
        self.episode_seed = np.zeros(n_envs, int)
        self.object_params: list[dict[str, Any]] = [{} for _ in range(n_envs)]
        # (N, nsensordata + A): sensordata | actuator_force of the current frames; a fresh array per step,
        # so the BatchState views into it stay valid
        self._ns = self.layout.nsensordata
        self._sens = np.zeros((n_envs, self._ns + a))
        self._unstable = np.zeros(n_envs, bool)
        # per env: (model, data, ctrl, sensordata row, actuator_force row, warning counters, model options,
        # disableflags with / without sensors) of its current scene (live views into MjData/MjModel)
        self._views: list[tuple[Any, ...]] = [()] * n_envs
        self._frames: list[list[dict[str, np.ndarray]]] = [[] for _ in range(n_envs)]
        threads = self.sim.num_threads or (os.cpu_count() or 1)
        self.num_threads = 1 if self.sim.physics_backend != "threads" else max(1, min(threads, n_envs))
        self._warp = None  # WarpPhysics: every world stepped at once on a Warp device (sim.physics_backend)
        if self.sim.physics_backend == "warp":
            from padhoi.sim.warp_physics import WarpPhysics

            self._warp = WarpPhysics(
                self.sim, self.objects, self.task.fixed_object, n_envs, device=self.sim.warp_device
            )
        self._chunks = [c for c in np.array_split(np.arange(n_envs), self.num_threads) if len(c)]
        # the main thread steps _chunks[0] itself: num_threads - 1 pool threads for the rest
        self._pool = ThreadPoolExecutor(len(self._chunks) - 1) if len(self._chunks) > 1 else None
        self.last_actions = np.zeros((n_envs, a), np.float32)
        self.state: BatchState | None = None

    # ------------------------------------------------------------------ seeding / scenes
    def seed(self, seed: int) -> None:
        """Reseed every env's generator (env i uses ``SeedSequence([seed, i])``)."""
        self.base_seed = int(seed)
        self.rngs = [np.random.default_rng([self.base_seed, i]) for i in range(self.n)]

    def _get_scene(self, env: int, obj_idx: int) -> Scene:
        cache = self._scene_cache[env]
        if obj_idx not in cache:
            scene = Scene(self.sim, self.objects[obj_idx], fixed=self.task.fixed_object)
            if getattr(self, "layout", scene.sensors) != scene.sensors:
                raise RuntimeError(
                    f"object {self.objects[obj_idx].object_id!r}: scene sensor layout differs from the batch's"
                )
            cache[obj_idx] = scene
        return cache[obj_idx]

    def precompile_scenes(self) -> int:
        """Compile every env's scene of every object now instead of at its first draw (each compile ≈ 5–7 ms;
        a run meets them all within its first minutes). For steady-state benchmarks; returns the scenes compiled."""
        before = sum(len(c) for c in self._scene_cache)
        for i in range(self.n):
            for k in range(len(self.objects)):
                self._get_scene(i, k)
        return sum(len(c) for c in self._scene_cache) - before

    # ------------------------------------------------------------------ reset
    def reset_env(self, i: int) -> None:
        """Start a new episode in env ``i`` (object, layout, mass/friction, optional RSI)."""
        rng = self.rngs[i]
        self.episode_seed[i] = int(rng.integers(2**31 - 1))
        ep_rng = np.random.default_rng(self.episode_seed[i])
        k = self._draw_object(ep_rng)
        scene = self._get_scene(i, k)
        obj = self.objects[k]
        scene_cfg = (
            self.task_cfg
        )  # where the episode starts: this stage's scenes, or a replayed earlier stage's
        if self.replay_cfgs and ep_rng.random() < self.replay_prob:
            scene_cfg = self.replay_cfgs[int(ep_rng.integers(len(self.replay_cfgs)))]
        layout = sample_layout(scene_cfg, obj, ep_rng)
        qpos = qvel = obj_state = None
        track: tuple[Any, int, float] | None = None
        if self.reset_state_fn is not None and ep_rng.random() < scene_cfg.rsi_prob:
            st = self.reset_state_fn(ep_rng)
            if isinstance(st, tuple):
                qpos, qvel = st
            else:  # object-aware RSI (``InteractionState``): that object, its pose relative to the humanoid
                k = self._object_index(st.object_id)
                scene, obj = self._get_scene(i, k), self.objects[k]
                layout = sample_layout(scene_cfg, obj, ep_rng)
                qpos, qvel, obj_state = st.qpos, st.qvel, st.object_state()
                if self.task.fixed_object:
                    # a fixed object keeps the layout's pose: the clip turns with it (its yaw, not the humanoid's)
                    dyaw = layout.object_yaw - float(heading_angle(np.asarray(obj_state[1], float)))
                    layout.humanoid_yaw = float(heading_angle(np.asarray(qpos[3:7], float))) + dyaw
                else:  # the object keeps the layout's xy (goal sampled around it); the humanoid is placed around it
                    dyaw = layout.humanoid_yaw - float(heading_angle(np.asarray(qpos[3:7], float)))
                rot = yaw_quat(np.array(dyaw))
                rel = quat_rotate(
                    rot, np.append(np.asarray(obj_state[0][:2], float) - np.asarray(qpos[:2], float), 0.0)
                )
                layout.humanoid_xy = layout.object_pos[:2] - rel[:2]
                layout.goal = self.task.clip_start_goal(  # e.g. carry: the clip's own put-down spot
                    scene_cfg,
                    st,
                    layout.goal,
                    lambda xy, rot=rot, o=layout.object_pos: o[:2] + quat_rotate(rot, np.append(xy, 0.0))[:2],
                )
                ref = getattr(st, "reference", None)
                if ref is not None:
                    track = (ref, int(st.frame), dyaw)
        self.rsi_object[i] = obj_state is not None
        scene.reset(layout, qpos, qvel, None if self.task.fixed_object else obj_state)
        if track is None:
            self.tracking.start(i, None)
        else:  # the start's floor correction (Scene.reset lifts a penetrating pose) shifts the reference too
            self.tracking.start(i, *track, layout.humanoid_xy, float(scene.data.qpos[2] - qpos[2]))
        self.scenes[i] = scene
        m, d = scene.model, scene.data
        on = int(m.opt.disableflags) & ~_DSBL_SENSOR
        self._views[i] = (
            m,
            d,
            d.ctrl,
            d.sensordata,
            d.actuator_force,
            d.warning.number,
            m.opt,
            on,
            on | _DSBL_SENSOR,
        )
        if self._warp is not None:
            self._warp.load(i, scene)
        self.obj_index[i] = k
        self.goal[i] = layout.goal
        self.extents[i] = obj.extents
        self.corners[i] = obj.corners()
        self.seat_box[i] = obj.seat_aabb()
        self.top_height[i] = obj.top_height()
        self.frame[i] = 0
        self.rsi_lift_frames[i] = 0
        self.obj_was_lifted[i] = False
        self.obj_hand_lifted[i] = False
        self.strict_run[i] = 0
        self.strict_best[i] = 0
        self.ep_return[i] = 0.0
        self.ep_success[i] = False
        self.success_frames[i] = 0
        self.object_params[i] = {
            **obj.params(),
            "mass_kg": layout.mass_kg,
            "friction": layout.friction,
            "fixed": self.task.fixed_object,
            "initial_object_pos": layout.object_pos.tolist(),
            "initial_object_yaw": layout.object_yaw,
        }
        self._frames[i] = []

    def _draw_object(self, rng: np.random.Generator) -> int:
        """Index of this episode's object: uniform over the set, or over those at most
        ``task_cfg.max_top_height`` high (curriculum); with ``task_cfg.unseen_object_prob`` = p, over the
        unseen ones with probability p, else over the seen ones."""
        limit = self.task_cfg.max_top_height
        p_unseen = self.task_cfg.unseen_object_prob
        if limit is None and p_unseen is None:
            return int(rng.integers(len(self.objects)))
        allowed = np.arange(len(self.objects))
        if limit is not None:
            allowed = np.flatnonzero(self._top_heights <= limit + 1e-9)
            if allowed.size == 0:
                raise ValueError(
                    f"{self.task.name}.max_top_height={limit} m is below every object's top "
                    f"(lowest {self._top_heights.min():.3f} m): raise it or add lower objects"
                )
        if p_unseen is not None:
            want = "unseen" if rng.random() < p_unseen else "seen"
            pool = np.array([j for j in allowed if self.objects[j].split == want], int)
            if pool.size == 0:
                raise ValueError(
                    f"{self.task.name}.unseen_object_prob={p_unseen} draws {want} objects but none of this "
                    f"env's {len(allowed)} objects is {want} (library split): set it to None or add {want} objects"
                )
            allowed = pool
        return int(allowed[rng.integers(allowed.size)])

    def _object_index(self, object_id: str) -> int:
        """Index of ``object_id`` in ``self.objects`` (object-aware RSI); raises if it is not in the set."""
        if object_id not in self._obj_ids:
            raise ValueError(f"RSI state needs object {object_id!r}, which is not among this env's objects")
        return self._obj_ids[object_id]

    def reset(self) -> np.ndarray:
        for i in range(self.n):
            self.reset_env(i)
        self.last_actions[:] = 0.0
        self.state = self.gather()
        obs = self.observe(self.state)
        self.last_amp_obs = self.amp(self.state)
        return obs

    # ------------------------------------------------------------------ physics
    def _physics_chunk(self, idx: np.ndarray, ctrl: np.ndarray, sens: np.ndarray) -> None:
        """Step envs ``idx`` one control step and copy their sensordata rows into ``sens`` (any thread)."""
        sub = self.sim.substeps
        step, step1, step2 = mujoco.mj_step, mujoco.mj_step1, mujoco.mj_step2
        views, unstable, ns = self._views, self._unstable, self._ns
        for i in idx:
            m, d, c, sd, af, warn, opt, sensors_on, sensors_off = views[i]
            c[:] = ctrl[i]
            opt.disableflags = sensors_off  # the state sensors are needed only after the last mj_step1
            step2(m, d)
            for _ in range(sub - 1):
                step(m, d)
            opt.disableflags = sensors_on
            step1(m, d)
            row = sens[i]
            row[:ns] = sd
            row[ns:] = af  # force of the last mj_step2 (what d.actuator_force holds after mj_step1)
            # MuJoCo silently resets data on a diverged step (BADQPOS/BADQVEL/BADQACC); never let that pass as motion
            unstable[i] = warn[_BADQPOS] + warn[_BADQVEL] + warn[_BADQACC] > 0

    def physics(self, ctrl: np.ndarray) -> None:
        """Write (N, A) PD targets and advance every scene one control step (fills a fresh sensordata buffer)."""
        if self._warp is not None:
            self._sens, self._unstable = self._warp.step(ctrl)
            return
        sens = np.empty_like(self._sens)
        if self._pool is None:
            self._physics_chunk(np.arange(self.n), ctrl, sens)
        else:
            futures = [self._pool.submit(self._physics_chunk, c, ctrl, sens) for c in self._chunks[1:]]
            self._physics_chunk(self._chunks[0], ctrl, sens)
            for f in futures:
                f.result()
        self._sens = sens

    # ------------------------------------------------------------------ state
    def _read_env(self, i: int, sens: np.ndarray) -> None:
        """Copy env ``i``'s current sensordata and divergence flag (valid after ``mj_forward``/``mj_step1``)."""
        _, _, _, sd, af, warn = self._views[i][:6]
        row = sens[i]
        row[: self._ns] = sd
        row[self._ns :] = af
        self._unstable[i] = warn[_BADQPOS] + warn[_BADQVEL] + warn[_BADQACC] > 0

    def gather(self, refresh: bool = True) -> BatchState:
        """Batch state of all scenes (world frame) decoded from the (N, nsensordata) buffer.

        ``refresh=False`` decodes the buffer the last :meth:`physics` call filled. The returned arrays
        are views of that step's buffer (never written again), vectorised over the batch."""
        if refresh:
            sens = np.empty_like(self._sens)
            for i in range(self.n):
                self._read_env(i, sens)
            self._sens = sens
        return self._decode(self._sens)

    def _decode(self, s: np.ndarray) -> BatchState:
        lay, n = self.layout, self.n
        if lay.obj_pos is not None:
            obj_pos, obj_quat = s[:, lay.obj_pos], s[:, lay.obj_quat]
            obj_linvel, obj_angvel = s[:, lay.obj_linvel], s[:, lay.obj_angvel]
        else:
            obj_pos, obj_linvel, obj_angvel = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
            obj_quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        joint_vel = s[:, lay.joint_vel]
        flags = lay.flags(s)
        return BatchState(
            body_pos=s[:, lay.body_pos].reshape(n, _NB, 3),
            body_quat=s[:, lay.body_quat].reshape(n, _NB, 4),
            body_linvel=s[:, lay.body_linvel].reshape(n, _NB, 3),
            body_angvel=s[:, lay.body_angvel].reshape(n, _NB, 3),
            joint_pos=s[:, lay.joint_pos],
            joint_vel=joint_vel,
            obj_pos=obj_pos,
            obj_quat=obj_quat,
            obj_linvel=obj_linvel,
            obj_angvel=obj_angvel,
            contacts=flags[:, :2],
            floor_contact=flags[:, 2],
            power=np.abs(s[:, self._ns :] * joint_vel).sum(1),  # actuators are in joint order
        )

    def context(self) -> TaskContext:
        return TaskContext(
            goal=self.goal,
            extents=self.extents,
            corners=self.corners,
            top_height=self.top_height,
            was_lifted=self.obj_was_lifted,
            seat_box=self.seat_box,
            hand_lifted=self.obj_hand_lifted,
        )

    def observe(self, state: BatchState) -> np.ndarray:
        """(N, obs_dim) float32: proprioception (223) + task observation."""
        prop = humanoid_obs(state.body_pos, state.body_quat, state.body_linvel, state.body_angvel)
        return np.concatenate([prop, self.task.task_obs(state, self.context())], 1)

    def amp(self, state: BatchState) -> np.ndarray:
        return amp_features(
            state.body_pos,
            state.body_quat,
            state.body_linvel,
            state.body_angvel,
            state.joint_pos,
            state.joint_vel,
        )

    def observe_and_amp(self, state: BatchState) -> tuple[np.ndarray, np.ndarray]:
        """``(observe(state), amp(state))`` sharing the heading-frame work (same values)."""
        prop, amp = humanoid_obs_and_amp(
            state.body_pos,
            state.body_quat,
            state.body_linvel,
            state.body_angvel,
            state.joint_pos,
            state.joint_vel,
            state.body_rotmat,
            state.heading_inv,
        )
        return np.concatenate([prop, self.task.task_obs(state, self.context())], 1), amp

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Advance all envs one control step; auto-resets finished envs (SB3 semantics)."""
        actions = np.clip(np.asarray(actions, np.float64).reshape(self.n, self.num_actions), -1.0, 1.0)
        prev = self.state
        if self.record_episodes:
            self._record(prev, actions)
        self.physics(self.spec.actions_to_ctrl(actions, self.sim.action_scale))
        self.last_actions = actions.astype(np.float32)
        self.frame += 1
        state = self.gather(refresh=False)
        ctx = self.context()
        obs, amp = self.observe_and_amp(state)
        task_r, _terms = self.task.reward(state, ctx, self.task_cfg.reward_weights)
        if self.tracking_triggers and self.task_cfg.tracking_trigger_m is not None:
            self._trigger_tracking(state)
        lost_track = self.tracking.mix(
            state, self.frame, task_r, self.task_cfg.tracking_weight, self.task_cfg.tracking_max_error_m
        )
        reward = task_r - self.task_cfg.power_coef * state.power
        success = self.task.success(state, ctx)
        self.ep_success |= success
        self.success_frames += success
        self.obj_hand_lifted |= self.task.hand_lift(state, ctx)  # ctx holds this array: strict carry sees it
        strict_now = self.task.strict_condition(state, ctx)
        self.strict_run = np.where(strict_now, self.strict_run + 1, 0)
        self.strict_best = np.maximum(self.strict_best, self.strict_run)
        head_low = state.body_pos[:, 2, 2] < self.task_cfg.fall_height
        # diverged physics or a blown-up object contact ends the episode as a failure (a "fall")
        unstable = self._unstable | ((state.obj_linvel**2).sum(-1) > MAX_OBJECT_SPEED_MPS**2)
        fell = (state.floor_contact & (self.frame > self.task_cfg.fall_grace_frames)) | head_low | unstable
        timeout = self.frame >= self.task_cfg.episode_frames
        dropped, lifted = self.task.drop_and_lift(state, ctx, self.obj_was_lifted)
        self.obj_was_lifted |= lifted
        done = fell | timeout | lost_track
        if self.task_cfg.terminate_on_drop:
            done |= dropped
        if self.task_cfg.terminate_on_success:
            done |= success
        self.ep_return += reward
        if self.rsi_object.any():  # object lifted: centre this much above its resting height (RSI figures)
            self.rsi_lift_frames += self.rsi_object & (
                state.obj_pos[:, 2] > self.extents[:, 2] / 2 + _LIFTED_M
            )
        # per-env infos from whole-batch conversions (rows of private copies: no per-element numpy calls)
        amp_rows, contact_rows = list(amp.copy()), list(state.contacts.copy())
        infos: list[dict[str, Any]] = [
            {
                "amp_obs": a_i,
                "unstable": u,
                "task_reward": r,
                "power": p,
                "success": s_i,
                "fell": f,
                "dropped": dr,
                "contacts": c,
            }
            for a_i, u, r, p, s_i, f, dr, c in zip(
                amp_rows,
                unstable.tolist(),
                task_r.astype(float).tolist(),
                state.power.tolist(),
                success.astype(bool).tolist(),
                fell.tolist(),
                dropped.tolist(),
                contact_rows,
                strict=False,
            )
        ]
        done_idx = np.flatnonzero(done)
        for i in done_idx.tolist():
            info = infos[i]
            info["terminal_observation"] = obs[i].copy()
            info["terminal_amp_obs"] = amp[i].copy()
            # a success stop is a truncation too: PPO bootstraps V(s_T) there, so ending the episode at
            # success never costs the agent the reward it would have kept collecting (no bonus needed)
            # a drop (terminate_on_drop) is a failure like a fall: terminal, no bootstrap
            info["TimeLimit.truncated"] = bool(
                (timeout[i] or success[i])
                and not fell[i]
                and not lost_track[i]
                and not (dropped[i] and self.task_cfg.terminate_on_drop)
            )
            info["lost_track"] = bool(lost_track[i])
            strict = self.strict_success(i, bool(fell[i]))
            info["episode"] = {
                "r": float(self.ep_return[i]),
                "l": int(self.frame[i]),
                "success": bool(self.ep_success[i]),
                "success_frames": int(self.success_frames[i]),
                "success_at_end": bool(success[i]),
                "strict_success": strict,
                "strict_frames": int(self.strict_best[i]),
            }
            info["rsi_object"] = float(self.rsi_object[i])
            info["rsi_lift_frac"] = (
                float(self.rsi_lift_frames[i] / max(int(self.frame[i]), 1))
                if self.rsi_object[i]
                else float("nan")
            )
            if self.record_episodes:
                self._finish_episode(
                    i, fell=bool(fell[i]), success_at_end=bool(success[i]), strict_success=strict
                )
        if len(done_idx):
            sens = self._sens.copy()  # the finished frames stay in the old buffer (infos, recordings)
            for i in done_idx.tolist():
                self.reset_env(i)
                self._read_env(i, sens)
            self._sens = sens
            state = self._decode(sens)  # = old state with the reset envs' rows replaced
            obs_new, amp_new = self.observe_and_amp(state)
            obs[done_idx] = obs_new[done_idx]
            amp[done_idx] = amp_new[done_idx]
        self.state = state
        self.last_amp_obs = amp
        return obs, reward.astype(np.float32), done, infos

    def _trigger_tracking(self, state: BatchState) -> None:
        """Untracked envs whose pelvis reached their object's trigger pose (``tracking_triggers``: frame 0 of a clip,
        within ``tracking_trigger_m`` in xy and 30° in heading, in the object's frame) start tracking that clip now:
        the reference is the clip placed at the object (as an RSI start there would be), its frame 0 at this frame."""
        radius = float(self.task_cfg.tracking_trigger_m)
        for i in np.flatnonzero(~self.tracking.tracked).tolist():
            st = self.tracking_triggers.get(self.objects[self.obj_index[i]].object_id)
            if st is None or st.reference is None:
                continue
            p = self.object_params[i]
            yaw = float(p["initial_object_yaw"]) - float(heading_angle(np.asarray(st.obj_quat, float)))
            obj_xy = np.asarray(p["initial_object_pos"], float)[:2]
            rel_clip = -np.asarray(
                st.obj_pos[:2], float
            )  # the clip's pelvis (at the xy origin) relative to its object
            c, s_ = np.cos(-yaw), np.sin(-yaw)
            d = state.body_pos[i, 0, :2] - obj_xy
            rel_env = np.array([c * d[0] - s_ * d[1], s_ * d[0] + c * d[1]])
            dh = (
                float(heading_angle(state.body_rotmat[i, 0]))
                - yaw
                - float(heading_angle(np.asarray(st.qpos[3:7])))
            )
            dh = (dh + np.pi) % (2 * np.pi) - np.pi
            if np.linalg.norm(rel_env - rel_clip) > radius or abs(dh) > np.deg2rad(30.0):
                continue
            anchor = obj_xy + quat_rotate(yaw_quat(np.array(yaw)), np.append(rel_clip, 0.0))[:2]
            self.tracking.start(i, st.reference, int(st.frame), yaw, anchor)
            self.tracking.frame0[i] = int(st.frame) - int(
                self.frame[i]
            )  # clip frame st.frame is this episode frame

    # ------------------------------------------------------------------ recording
    def _record(self, state: BatchState, actions: np.ndarray) -> None:
        for i in range(self.n):
            self._frames[i].append(
                {
                    "body_pos": state.body_pos[i],
                    "body_quat": state.body_quat[i],
                    "body_linvel": state.body_linvel[i],
                    "body_angvel": state.body_angvel[i],
                    "actions": actions[i],
                    "obj_pos": state.obj_pos[i],
                    "obj_quat": state.obj_quat[i],
                    "contacts": state.contacts[i],
                }
            )

    def strict_success(self, i: int, fell: bool) -> bool:
        """Env ``i``'s episode (ending now) met the task's strict success: its strict condition held
        ``strict_hold_frames`` frames in a row (up to the last frame for ``strict_until_end`` tasks) and it did not
        fall."""
        frames = self.strict_run[i] if self.task.strict_until_end else self.strict_best[i]
        return bool(not fell and frames >= self.task.strict_hold_frames)

    def _finish_episode(self, i: int, fell: bool, success_at_end: bool, strict_success: bool = False) -> None:
        frames = self._frames[i]
        if not frames:
            return
        arrays = {k: np.stack([f[k] for f in frames]) for k in frames[0]}
        self.completed_episodes.append(
            EpisodeRecord(
                **arrays,
                task=self.task.name,
                object_id=self.objects[self.obj_index[i]].object_id,
                text=self.task.text,
                success=bool(self.ep_success[i]),
                fell=fell,
                seed=int(self.episode_seed[i]),
                figures={
                    "return": float(self.ep_return[i]),
                    "frames": float(len(frames)),
                    "success_frames": float(self.success_frames[i]),
                    "success_at_end": float(success_at_end),
                    "strict_success": float(strict_success),
                    "strict_frames": float(self.strict_best[i]),
                },
                object_params=self.object_params[i],
                goal=self.goal[i].copy(),
                fps=float(self.sim.control_hz),
            )
        )
        self._frames[i] = []

    def pop_episodes(self) -> list[EpisodeRecord]:
        """Finished recorded episodes since the last call."""
        out, self.completed_episodes = self.completed_episodes, []
        return out

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


class HOIVecEnv(VecEnv):
    """stable-baselines3 VecEnv over :class:`BatchedHOISim` (Box(-1, 1) actions, float32 obs)."""

    render_mode = None

    def __init__(self, sim: BatchedHOISim) -> None:
        self.sim = sim
        obs_space = gym.spaces.Box(-np.inf, np.inf, (sim.obs_dim,), np.float32)
        act_space = gym.spaces.Box(-1.0, 1.0, (sim.num_actions,), np.float32)
        super().__init__(sim.n, obs_space, act_space)
        self._actions: np.ndarray | None = None

    @property
    def amp_obs_dim(self) -> int:
        return self.sim.amp_dim

    @property
    def last_amp_obs(self) -> np.ndarray:
        """(N, amp_dim) AMP features of the frames the last returned observations describe."""
        return self.sim.last_amp_obs

    def set_reset_state_fn(self, fn: ResetStateFn | None, rsi_prob: float | None = None) -> None:
        """Install a reference-state-initialisation sampler (e.g. ``ReferenceMotion.sample_state``)."""
        self.sim.reset_state_fn = fn
        if rsi_prob is not None:
            self.sim.task_cfg = self.sim.task_cfg.model_copy(update={"rsi_prob": float(rsi_prob)})

    def reset(self) -> np.ndarray:
        if any(s is not None for s in self._seeds):
            first = next(s for s in self._seeds if s is not None)
            self.sim.seed(int(first))
        self._reset_seeds()
        self._reset_options()
        return self.sim.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async(actions)")
        obs, rew, done, infos = self.sim.step(self._actions)
        self._actions = None
        return obs, rew, done, infos

    def close(self) -> None:
        self.sim.close()

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        target = self if attr_name in ("render_mode",) or not hasattr(self.sim, attr_name) else self.sim
        return [getattr(target, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.sim, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        fn = getattr(self.sim, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> list[None]:
        return [None] * self.num_envs


class HOIEnv(gym.Env):
    """Gymnasium single-scene env (same task/obs/reward as the VecEnv, no auto-reset)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        task: str = "carry",
        objects: Sequence[Any] | str | None = None,
        sim: SimConfig | None = None,
        task_config: TaskConfig | None = None,
        reset_state_fn: ResetStateFn | None = None,
    ) -> None:
        cfg = (sim or SimConfig()).model_copy(update={"physics_backend": "serial"})
        self.core = BatchedHOISim(task, 1, objects, cfg, task_config, seed=0, reset_state_fn=reset_state_fn)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.core.obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.core.num_actions,), np.float32)
        self._needs_reset = True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed(seed)
        self.core.reset_env(0)
        self.core.state = self.core.gather()
        self.core.last_amp_obs = self.core.amp(self.core.state)
        self._needs_reset = False
        obs = self.core.observe(self.core.state)[0]
        return obs, {"amp_obs": self.core.last_amp_obs[0]}

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("HOIEnv.step() before reset(); call env.reset() first")
        core = self.core
        # run one step without the core's auto-reset: temporarily remember the finished state
        obs, rew, done, infos = core.step(np.asarray(action)[None])
        info = infos[0]
        terminated = bool(done[0]) and not info.get("TimeLimit.truncated", False)
        truncated = bool(done[0]) and info.get("TimeLimit.truncated", False)
        if done[0]:
            obs = info["terminal_observation"][None]
            self._needs_reset = True
        return obs[0], float(rew[0]), terminated, truncated, info


def make_vec_env(
    task: str,
    n_envs: int,
    objects: Sequence[Any] | str | None = None,
    sim: SimConfig | None = None,
    task_config: TaskConfig | None = None,
    seed: int = 0,
    reset_state_fn: ResetStateFn | None = None,
    record_episodes: bool = False,
) -> HOIVecEnv:
    """SB3 VecEnv of ``n_envs`` scenes of ``task`` ("carry"|"sit"|"climb").

    ``objects``: list of ``SceneObject``/``ObjectAsset``/catalog dicts, a path to an ``objects``
    artifact, or None for the built-in fallback set.
    """
    return HOIVecEnv(
        BatchedHOISim(task, n_envs, objects, sim, task_config, seed, reset_state_fn, record_episodes)
    )


def make_env(task: str = "carry", **kwargs) -> HOIEnv:
    return HOIEnv(task, **kwargs)


__all__ = ["BatchedHOISim", "HOIVecEnv", "HOIEnv", "make_vec_env", "make_env", "ResetStateFn"]
