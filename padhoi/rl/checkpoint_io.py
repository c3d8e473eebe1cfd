"""Reading the SB3 parts of a training checkpoint as data only (SECURITY.md, "trust boundary").

**Observation normaliser.** SB3 saves ``VecNormalize`` by pickling the whole wrapper (``vecnormalize.pkl``);
loading that pickle runs whatever it names. padhoi writes the statistics as JSON instead
(``vecnormalize.json``: ``{"format": "padhoi.rl.vecnormalize", "version": 1, "obs_mean", "obs_var", "obs_count",
"ret_mean", "ret_var", "ret_count", "clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward"}``)
and reads a legacy ``vecnormalize.pkl`` through the restricted unpickler (``padhoi.safe_load``), where the
SB3/gymnasium classes it names are inert :class:`~padhoi.safe_load.Opaque` stand-ins.

**PPO zip.** ``PPO.load`` reads the ``*.pth`` members with ``torch.load(weights_only=True)`` but decodes every
``":serialized:"`` entry of the ``data`` JSON with ``cloudpickle.loads`` (policy class, policy kwargs, spaces,
schedules, rollout buffer class, last observations, episode-info deques): code execution from a data file.
:func:`load_ppo` rebuilds each of those entries from the readable part of the JSON (or the caller's
``custom_objects`` / the env) and hands them to SB3 as ``custom_objects``, so SB3 never unpickles one; an entry
it does not know is refused.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from padhoi.safe_load import Opaque, UnsafeDataError, load_pickle, opaque

NORMALISER_FILE = "vecnormalize.json"
LEGACY_NORMALISER_FILE = "vecnormalize.pkl"  # SB3's pickle, written by padhoi before the JSON file
NORMALISER_FORMAT = "padhoi.rl.vecnormalize"
NORMALISER_VERSION = 1

# legacy vecnormalize.pkl: SB3 / gymnasium classes and numpy's random-state constructors, all inert stand-ins
_LEGACY_NORMALISER_GLOBALS: dict[tuple[str, str], Any] = {
    ("stable_baselines3.common.vec_env.vec_normalize", "VecNormalize"): Opaque,
    ("stable_baselines3.common.running_mean_std", "RunningMeanStd"): Opaque,
    ("gymnasium.spaces.box", "Box"): Opaque,
    ("gym.spaces.box", "Box"): Opaque,
    ("numpy.random._pickle", "__generator_ctor"): opaque,
    ("numpy.random._pickle", "__bit_generator_ctor"): opaque,
    ("numpy.random._pickle", "__randomstate_ctor"): opaque,
    ("numpy.random._pcg64", "PCG64"): Opaque,
    ("numpy.random._mt19937", "MT19937"): Opaque,
    ("numpy.random.bit_generator", "SeedSequence"): Opaque,
    ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"): opaque,
}


@dataclass
class NormaliserStats:
    """``VecNormalize`` running statistics and settings as plain data (``obs_*`` None when ``norm_obs`` is off)."""

    obs_mean: np.ndarray | None
    obs_var: np.ndarray | None
    obs_count: float
    ret_mean: float
    ret_var: float
    ret_count: float
    clip_obs: float = 10.0
    clip_reward: float = 10.0
    gamma: float = 0.99
    epsilon: float = 1e-8
    norm_obs: bool = True
    norm_reward: bool = False

    @classmethod
    def from_vecnormalize(cls, venv: Any) -> NormaliserStats:
        obs = venv.obs_rms if venv.norm_obs else None
        if isinstance(obs, dict):
            raise ValueError("VecNormalize with a Dict observation space is not supported by padhoi")
        return cls(
            None if obs is None else np.asarray(obs.mean, np.float64),
            None if obs is None else np.asarray(obs.var, np.float64),
            float(obs.count) if obs is not None else 0.0,
            float(venv.ret_rms.mean),
            float(venv.ret_rms.var),
            float(venv.ret_rms.count),
            float(venv.clip_obs),
            float(venv.clip_reward),
            float(venv.gamma),
            float(venv.epsilon),
            bool(venv.norm_obs),
            bool(venv.norm_reward),
        )

    def to_json(self) -> dict[str, Any]:
        return {
            "format": NORMALISER_FORMAT,
            "version": NORMALISER_VERSION,
            "obs_mean": None if self.obs_mean is None else self.obs_mean.tolist(),
            "obs_var": None if self.obs_var is None else self.obs_var.tolist(),
            "obs_count": self.obs_count,
            "ret_mean": self.ret_mean,
            "ret_var": self.ret_var,
            "ret_count": self.ret_count,
            "clip_obs": self.clip_obs,
            "clip_reward": self.clip_reward,
            "gamma": self.gamma,
            "epsilon": self.epsilon,
            "norm_obs": self.norm_obs,
            "norm_reward": self.norm_reward,
        }

    @classmethod
    def from_mapping(cls, d: Any, where: str) -> NormaliserStats:
        """From the JSON dict (or the state of a legacy pickle's stand-ins); checks every field's type."""

        def num(key: str, default: float | None = None) -> float:
            v = d.get(key, default)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not np.isfinite(float(v)):
                raise ValueError(f"{where}: normaliser field {key!r} must be a finite number, got {v!r}")
            return float(v)

        def arr(key: str) -> np.ndarray | None:
            v = d.get(key)
            if v is None:
                return None
            a = np.asarray(v)
            if not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)):
                raise ValueError(f"{where}: normaliser field {key!r} must be an array of finite numbers")
            return a.astype(np.float64)

        if not isinstance(d, dict):
            raise ValueError(f"{where}: not a padhoi normaliser file (expected a JSON object)")
        out = cls(
            arr("obs_mean"),
            arr("obs_var"),
            num("obs_count", 0.0),
            num("ret_mean", 0.0),
            num("ret_var", 1.0),
            num("ret_count", 1e-4),
            num("clip_obs", 10.0),
            num("clip_reward", 10.0),
            num("gamma", 0.99),
            num("epsilon", 1e-8),
            bool(d.get("norm_obs", True)),
            bool(d.get("norm_reward", False)),
        )
        if out.norm_obs and (out.obs_mean is None or out.obs_var is None):
            raise ValueError(f"{where}: norm_obs is on but obs_mean/obs_var are missing")
        if out.obs_mean is not None and (out.obs_var is None or out.obs_mean.shape != out.obs_var.shape):
            raise ValueError(f"{where}: obs_mean and obs_var must have the same shape")
        if out.obs_var is not None and np.any(out.obs_var < 0):
            raise ValueError(f"{where}: obs_var has negative entries")
        return out

    def obs_rms(self) -> Any:
        """The observation statistics as an SB3 ``RunningMeanStd``."""
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        if self.obs_mean is None or self.obs_var is None:
            raise ValueError("this normaliser does not normalise observations (norm_obs is off)")
        rms = RunningMeanStd(shape=self.obs_mean.shape)
        rms.mean, rms.var, rms.count = self.obs_mean.copy(), self.obs_var.copy(), self.obs_count
        return rms

    def wrap(self, venv: Any, training: bool = True) -> Any:
        """A ``VecNormalize`` around ``venv`` with these statistics (what ``VecNormalize.load`` did)."""
        from stable_baselines3.common.vec_env import VecNormalize

        out = VecNormalize(
            venv,
            training=training,
            norm_obs=self.norm_obs,
            norm_reward=self.norm_reward,
            clip_obs=self.clip_obs,
            clip_reward=self.clip_reward,
            gamma=self.gamma,
            epsilon=self.epsilon,
        )
        if self.norm_obs:
            if tuple(out.obs_rms.mean.shape) != tuple(self.obs_mean.shape):  # type: ignore[union-attr]
                raise ValueError(
                    f"normaliser statistics have shape {self.obs_mean.shape}, the environment's observations "  # type: ignore[union-attr]
                    f"{out.obs_rms.mean.shape}; the checkpoint belongs to another observation layout"
                )
            out.obs_rms = self.obs_rms()
        out.ret_rms.mean, out.ret_rms.var, out.ret_rms.count = (
            np.float64(self.ret_mean),
            np.float64(self.ret_var),
            self.ret_count,
        )
        return out


def write_normaliser(venv: Any, folder: str | os.PathLike) -> Path:
    """Write ``folder/vecnormalize.json`` from a live ``VecNormalize``; returns its path."""
    path = Path(folder) / NORMALISER_FILE
    path.write_text(json.dumps(NormaliserStats.from_vecnormalize(venv).to_json()))
    return path


def has_normaliser(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` holds normaliser statistics (JSON or the legacy pickle)."""
    f = Path(folder)
    return (f / NORMALISER_FILE).exists() or (f / LEGACY_NORMALISER_FILE).exists()


def read_normaliser(folder: str | os.PathLike) -> NormaliserStats:
    """The statistics in ``folder``: ``vecnormalize.json``, else a legacy ``vecnormalize.pkl`` read as data."""
    f = Path(folder)
    if (f / NORMALISER_FILE).exists():
        p = f / NORMALISER_FILE
        try:
            d = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{p}: not a JSON normaliser file: {exc}") from exc
        if not isinstance(d, dict) or d.get("format") != NORMALISER_FORMAT:
            raise ValueError(f"{p}: not a padhoi normaliser file (format {NORMALISER_FORMAT!r} expected)")
        return NormaliserStats.from_mapping(d, str(p))
    p = f / LEGACY_NORMALISER_FILE
    if not p.exists():
        raise FileNotFoundError(
            f"{f}: no {NORMALISER_FILE} or {LEGACY_NORMALISER_FILE} (normaliser statistics)"
        )
    return read_legacy_normaliser(p)


def read_legacy_normaliser(path: str | os.PathLike) -> NormaliserStats:
    """An SB3 ``vecnormalize.pkl`` through the restricted unpickler: only its statistics are kept."""
    p = Path(path)
    obj = load_pickle(
        p,
        _LEGACY_NORMALISER_GLOBALS,
        what="VecNormalize pickle",
        hint="a vecnormalize.pkl holds only SB3 VecNormalize/RunningMeanStd, gymnasium Box and numpy data",
    )
    state = getattr(obj, "__dict__", None) if isinstance(obj, Opaque) else None
    if not isinstance(state, dict) or "ret_rms" not in state:
        raise ValueError(f"{p}: not a pickled SB3 VecNormalize (no ret_rms)")

    def rms(name: str) -> dict[str, Any]:
        r = state.get(name)
        if r is None:
            return {}
        if not isinstance(r, Opaque):
            raise ValueError(f"{p}: {name} is a {type(r).__name__}, expected a RunningMeanStd")
        return r.__dict__

    norm_obs = bool(state.get("norm_obs", True))
    obs, ret = rms("obs_rms") if norm_obs else {}, rms("ret_rms")
    d = {
        "obs_mean": obs.get("mean"),
        "obs_var": obs.get("var"),
        "obs_count": obs.get("count", 0.0),
        "ret_mean": ret.get("mean", 0.0),
        "ret_var": ret.get("var", 1.0),
        "ret_count": ret.get("count", 1e-4),
        **{k: state[k] for k in ("clip_obs", "clip_reward", "gamma", "epsilon") if k in state},
        "norm_obs": norm_obs,
        "norm_reward": bool(state.get("norm_reward", False)),
    }
    for k in ("ret_mean", "ret_var", "obs_count", "ret_count"):
        if isinstance(d[k], np.ndarray) and d[k].size == 1:
            d[k] = d[k].reshape(()).item()
    return NormaliserStats.from_mapping(d, str(p))


# --------------------------------------------------------------------------- PPO zip without cloudpickle
_ACTIVATIONS = {"ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU"}
_PLAIN_POLICY_KWARGS = {
    "net_arch",
    "log_std_init",
    "ortho_init",
    "full_std",
    "use_expln",
    "squash_output",
    "share_features_extractor",
    "normalize_images",
}
_CONSTANT_SCHEDULE = re.compile(r"^ConstantSchedule\(val=([-+0-9.eE]+|inf)\)$")
# entries SB3 stores pickled that hold only run-time state: rebuilt empty (SB3 recreates them on learn())
_RESET_TO_NONE = (
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "ep_info_buffer",
    "ep_success_buffer",
    "rollout_buffer_class",
    "lr_schedule",
)


def _refuse(where: str, key: str, entry: dict[str, Any], why: str) -> UnsafeDataError:
    return UnsafeDataError(
        f"{where}: refusing to unpickle the SB3 data entry {key!r} ({entry.get(':type:', '?')}): {why}"
    )


def _policy_kwargs(where: str, entry: dict[str, Any]) -> dict[str, Any]:
    from torch import nn

    out: dict[str, Any] = {}
    for k, v in entry.items():
        if k in (":type:", ":serialized:"):
            continue
        if k == "activation_fn":
            m = re.fullmatch(r"<class 'torch\.nn\.modules\.activation\.(\w+)'>", str(v))
            if m is None or m.group(1) not in _ACTIVATIONS:
                raise _refuse(
                    where, "policy_kwargs", entry, f"activation_fn {v!r} is not one of {sorted(_ACTIVATIONS)}"
                )
            out[k] = getattr(nn, m.group(1))
        elif k in _PLAIN_POLICY_KWARGS and not isinstance(v, str):
            out[k] = v
        else:
            raise _refuse(
                where, "policy_kwargs", entry, f"policy_kwargs[{k!r}]={v!r} is not plain data padhoi rebuilds"
            )
    return out


def _box(where: str, key: str, entry: dict[str, Any], env_space: Any | None) -> Any:
    from gymnasium import spaces

    if "spaces.box.Box" not in str(entry.get(":type:", "")):
        raise _refuse(where, key, entry, "only gymnasium Box spaces are rebuilt")
    shape = tuple(int(s) for s in entry.get("_shape", ()))
    if env_space is not None:
        if tuple(env_space.shape) != shape:
            raise ValueError(
                f"{where}: {key} has shape {shape}, the environment's {tuple(env_space.shape)}; "
                "the checkpoint belongs to another observation/action layout"
            )
        return env_space

    def bound(name: str) -> np.ndarray:
        tokens = str(entry.get(name, "")).replace("[", " ").replace("]", " ").split()
        if "..." in tokens:  # numpy summarised a long array: only a uniform bound can be rebuilt
            vals = {t for t in tokens if t != "..."}
            if len(vals) != 1:
                raise _refuse(where, key, entry, f"{name} is summarised and not uniform")
            return np.full(shape, float(vals.pop()))
        try:
            return np.asarray([float(t) for t in tokens], np.float64).reshape(shape)
        except ValueError as exc:
            raise _refuse(where, key, entry, f"{name} is not readable ({exc})") from None

    dtype = np.dtype(str(entry.get("dtype", "float32")))
    if dtype.kind != "f":
        raise _refuse(where, key, entry, f"dtype {dtype} is not a float Box")
    return spaces.Box(bound("low").astype(dtype), bound("high").astype(dtype), shape=shape, dtype=dtype)


def _schedule(where: str, key: str, entry: dict[str, Any]) -> float:
    m = _CONSTANT_SCHEDULE.match(str(entry.get("value_schedule", "")))
    if m is None:
        raise _refuse(where, key, entry, "only constant schedules are rebuilt; pass it in custom_objects")
    return float(m.group(1))


def safe_custom_objects(
    path: str | os.PathLike, env: Any | None = None, custom_objects: dict[str, Any] | None = None
) -> dict[str, Any]:
    """``custom_objects`` for ``PPO.load(path)`` that cover every cloudpickled entry of the zip's ``data`` JSON
    (the caller's own entries win), so that SB3 unpickles none of them; raises ``UnsafeDataError`` for an entry
    padhoi cannot rebuild from plain data."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    where = str(path)
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data").decode())
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{where}: not an SB3 model zip with a 'data' JSON entry: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{where}: the zip's 'data' entry is not a JSON object")
    out = dict(custom_objects or {})
    for key, entry in data.items():
        if key in out or not (isinstance(entry, dict) and ":serialized:" in entry):
            continue
        if key == "policy_class":
            if "ActorCriticPolicy" not in str(entry.get("__init__", "")):
                raise _refuse(where, key, entry, "padhoi rebuilds only the MlpPolicy (ActorCriticPolicy)")
            out[key] = ActorCriticPolicy
        elif key == "policy_kwargs":
            out[key] = _policy_kwargs(where, entry)
        elif key in ("observation_space", "action_space"):
            out[key] = _box(where, key, entry, None if env is None else getattr(env, key))
        elif key in ("clip_range", "clip_range_vf"):
            out[key] = _schedule(where, key, entry)
        elif key in _RESET_TO_NONE:
            out[key] = None
        else:
            raise _refuse(where, key, entry, "padhoi does not rebuild it; pass it in custom_objects")
    return out


def load_ppo(
    path: str | os.PathLike,
    env: Any | None = None,
    device: str = "auto",
    custom_objects: dict[str, Any] | None = None,
) -> Any:
    """``PPO.load`` without unpickling anything: the ``data`` entries through :func:`safe_custom_objects`,
    the tensors with SB3's ``torch.load(weights_only=True)``."""
    from stable_baselines3 import PPO

    objs = safe_custom_objects(path, env, custom_objects)
    try:
        return PPO.load(str(path), env=env, device=device, custom_objects=objs)
    except pickle.UnpicklingError:
        raise UnsafeDataError(
            f"{path}: refusing to load a pickled object from a tensor file (*.pth) in this SB3 zip "
            "(torch.load(weights_only=True) takes tensors, numbers, strings, lists, dicts)"
        ) from None


__all__ = [
    "LEGACY_NORMALISER_FILE",
    "NORMALISER_FILE",
    "NormaliserStats",
    "has_normaliser",
    "load_ppo",
    "read_legacy_normaliser",
    "read_normaliser",
    "safe_custom_objects",
    "write_normaliser",
]
