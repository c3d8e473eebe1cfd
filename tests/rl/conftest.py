"""Tiny fixtures for the RL tests: a fake AMP VecEnv and synthetic reference transitions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import VecEnv

torch.set_num_threads(1)


class FakeAMPVecEnv(VecEnv):
    """Point masses chasing a target; AMP features = (position, velocity) per frame (F = 4).

    Reports infos like the simulator: ``amp_obs`` (post-step frame), ``terminal_amp_obs`` at episode
    ends, ``task_reward``, ``power``; attribute ``last_amp_obs`` (post-reset frames).
    """

    def __init__(self, n: int = 4, horizon: int = 10, seed: int = 0) -> None:
        super().__init__(
            n, gym.spaces.Box(-np.inf, np.inf, (4,), np.float32), gym.spaces.Box(-1, 1, (2,), np.float32)
        )
        self.rng = np.random.default_rng(seed)
        self.horizon = horizon
        self.pos = np.zeros((n, 2))
        self.vel = np.zeros((n, 2))
        self.t = np.zeros(n, int)
        self._a = None

    def _obs(self):
        return np.concatenate([self.pos, self.vel], 1).astype(np.float32)

    @property
    def last_amp_obs(self):
        return self._obs()

    def reset(self):
        self.pos = self.rng.uniform(-1, 1, (self.num_envs, 2))
        self.vel[:] = 0
        self.t[:] = 0
        return self._obs()

    def step_async(self, actions):
        self._a = np.asarray(actions, float)

    def step_wait(self):
        self.vel = 0.9 * self.vel + 0.1 * self._a
        self.pos = self.pos + self.vel
        self.t += 1
        obs = self._obs()
        task = np.exp(-(self.pos**2).sum(1))
        power = (self._a**2).sum(1) * 10
        done = self.t >= self.horizon
        infos = []
        for i in range(self.num_envs):
            inf = {"amp_obs": obs[i].copy(), "task_reward": float(task[i]), "power": float(power[i])}
            if done[i]:
                inf["terminal_observation"] = obs[i].copy()
                inf["terminal_amp_obs"] = obs[i].copy()
                inf["TimeLimit.truncated"] = True
                self.pos[i] = self.rng.uniform(-1, 1, 2)
                self.vel[i] = 0
                self.t[i] = 0
            infos.append(inf)
        obs = self._obs()
        return obs, (task - 0.01 * power).astype(np.float32), done, infos

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * self.num_envs

    def set_attr(self, attr_name, value, indices=None):
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self, method_name)(*args, **kwargs)] * self.num_envs

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * self.num_envs


@pytest.fixture
def fake_env():
    return FakeAMPVecEnv()
