"""No code runs from a data file (SECURITY.md): every loader of a user-given file refuses a pickle that names a
callable, with one line naming the file, and the payload never runs (its marker file is never created). The legit
files (shipped experts, retargeter, legacy SB3 normaliser pickles and PPO zips) still load; implausible motion
files are refused naming the field."""

from __future__ import annotations

import base64
import json
import os
import pathlib
import pickle
import shutil
import types
import zipfile
from pathlib import Path

import joblib
import numpy as np
import pytest
import torch

from padhoi.motion.record import MotionRecordError
from padhoi.safe_load import UnsafeDataError

REPO = Path(__file__).resolve().parents[2]
EXPERTS = REPO / "padhoi" / "assets" / "experts"
SIT_LATEST = REPO / "checkpoints" / "sit_authored" / "sit" / "latest"
REFUSED = "refusing to"


class _Touch:
    """Unpickling this creates ``marker`` (a stand-in for any code a swapped file could run)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


class _System:
    """Unpickling this runs a shell command that creates ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture(params=["path_touch", "os_system"])
def payload(request, tmp_path):
    """``(object whose unpickling creates marker, marker)``; the marker must never appear."""
    marker = tmp_path / f"pwned_{request.param}"
    obj = _Touch(marker) if request.param == "path_touch" else _System(marker)
    yield obj, marker
    assert not marker.exists(), f"the payload ran: {marker} exists"


def test_payloads_are_live(tmp_path):
    """Plain ``pickle.loads`` does run the payload (so the refusals below are meaningful)."""
    marker = tmp_path / "live"
    pickle.loads(pickle.dumps(_Touch(marker)))
    assert marker.exists()


# --------------------------------------------------------------------------- OMOMO joblib / pickle
@pytest.mark.parametrize("nesting", ["value", "object_array", "plain_pickle"])
def test_omomo_joblib_refuses_code(tmp_path, payload, nesting):
    from padhoi.motion.smpl_param_loaders import load_omomo_joblib

    obj, _ = payload
    p = tmp_path / "evil_diffusion_manip_seq_joints24.p"
    if nesting == "value":
        joblib.dump({0: {"seq_name": "sub1_box_000", "trans": obj}}, p)
    elif nesting == "object_array":
        joblib.dump({0: {"trans": np.array([obj], dtype=object)}}, p)
    else:
        p.write_bytes(pickle.dumps({0: obj}))
    with pytest.raises(MotionRecordError, match=REFUSED) as info:
        load_omomo_joblib(p)
    msg = str(info.value)
    assert str(p) in msg and "\n" not in msg and ("Path.touch" in msg or "system" in msg)


def test_omomo_source_and_viz_cli_refuse_code(tmp_path, payload):
    """The motions stage's ``load_source`` and ``padhoi viz motion omomo:<clip> --path`` (same loader)."""
    from typer.testing import CliRunner

    from padhoi.motion.configuration_motion import MotionSourceConfig
    from padhoi.motion.loaders import load_source
    from padhoi.viz.cli import app

    obj, _ = payload
    p = tmp_path / "evil.p"
    joblib.dump({0: obj}, p)
    with pytest.raises(MotionRecordError, match=REFUSED):
        load_source(MotionSourceConfig(name="om", kind="omomo", path=str(p)))
    res = CliRunner().invoke(app, ["motion", "omomo:x", "--path", str(p), "--out", str(tmp_path / "m.mp4")])
    assert res.exit_code == 2 and "refusing" in res.output


# --------------------------------------------------------------------------- AMASS npz
def test_amass_npz_object_array_is_not_unpickled(tmp_path, payload):
    from padhoi.motion.smpl_param_loaders import load_amass_npz

    obj, _ = payload
    p = tmp_path / "evil.npz"
    np.savez(
        p,
        poses=np.zeros((4, 156)),
        trans=np.zeros((4, 3)),
        mocap_framerate=np.array(60.0),
        gender=np.array([obj], dtype=object),
    )
    with pytest.raises(MotionRecordError, match="'gender' is a pickled object array") as info:
        load_amass_npz(p)
    assert str(p) in str(info.value)


# --------------------------------------------------------------------------- torch checkpoints
def _expert_loader(p):
    from padhoi.rl.policy import ExpertPolicy

    return ExpertPolicy.load(p)


def _disc_loader(p):
    from padhoi.rl.amp import load_discriminator

    return load_discriminator(p)


def _retargeter_loader(p):
    from padhoi.retarget.modeling_retarget import load_model

    return load_model(p)


def _omomo_demo_loader(p):
    from padhoi.motion.holosoma_loaders import load_omomo_demo_file

    return load_omomo_demo_file(p)


@pytest.mark.parametrize("loader", [_expert_loader, _disc_loader, _retargeter_loader, _omomo_demo_loader])
def test_torch_checkpoints_refuse_code(tmp_path, payload, loader):
    obj, _ = payload
    p = tmp_path / "evil.pt"
    torch.save({"format": "padhoi.rl.expert", "disc": {}, "state_dict": obj}, p)
    with pytest.raises(ValueError, match=REFUSED) as info:
        loader(p)
    assert str(p) in str(info.value)


# --------------------------------------------------------------------------- SB3 normaliser and PPO zip
def test_vecnormalize_pickle_refuses_code(tmp_path, payload):
    from padhoi.rl.checkpoint_io import read_normaliser
    from padhoi.rl.training_checkpoint import export_checkpoint

    obj, _ = payload
    folder = tmp_path / "latest"
    folder.mkdir()
    shutil.copy2(SIT_LATEST / "ppo.zip", folder / "ppo.zip")
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(obj))
    with pytest.raises(UnsafeDataError, match=REFUSED) as info:
        read_normaliser(folder)
    assert str(folder / "vecnormalize.pkl") in str(info.value)
    with pytest.raises(UnsafeDataError, match=REFUSED):
        export_checkpoint(folder)
    assert not (folder / "policy.pt").exists()


def _rewrite_zip(
    src: Path, dst: Path, data: dict | None = None, members: dict[str, bytes] | None = None
) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            blob = zin.read(name)
            if name == "data" and data is not None:
                blob = json.dumps(data).encode()
            if members and name in members:
                blob = members[name]
            zout.writestr(name, blob)


def _sb3_data() -> dict:
    with zipfile.ZipFile(SIT_LATEST / "ppo.zip") as z:
        return json.loads(z.read("data"))


def _serialized(obj) -> str:
    import cloudpickle

    return base64.b64encode(cloudpickle.dumps(obj)).decode()


def test_ppo_zip_pickled_entries_are_never_unpickled(tmp_path):
    """SB3 decodes ``":serialized:"`` entries of the zip's ``data`` JSON with cloudpickle (checked here on plain
    ``PPO.load``); padhoi's :func:`load_ppo` rebuilds them from plain data, so a swapped entry never runs."""
    from stable_baselines3 import PPO

    from padhoi.rl.checkpoint_io import load_ppo

    data = _sb3_data()
    serialized = sorted(k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v)
    assert {"policy_class", "policy_kwargs", "observation_space", "_last_obs"} <= set(serialized)
    live, marker = tmp_path / "live", tmp_path / "pwned"
    for key in serialized:
        data[key][":serialized:"] = _serialized(_Touch(marker))
    evil = tmp_path / "ppo.zip"
    _rewrite_zip(SIT_LATEST / "ppo.zip", evil, data)
    model = load_ppo(evil, device="cpu")
    assert not marker.exists()
    assert model.num_timesteps == data["num_timesteps"] and model.observation_space.shape == (262,)
    one = dict(_sb3_data())
    one["policy_class"][":serialized:"] = _serialized(_Touch(live))
    _rewrite_zip(SIT_LATEST / "ppo.zip", tmp_path / "live.zip", one)
    with pytest.raises(Exception):  # noqa: B017 - whatever SB3 makes of a path as policy class
        PPO.load(str(tmp_path / "live.zip"), device="cpu")
    assert live.exists(), "plain PPO.load unpickles the data entries (the reason load_ppo exists)"


def test_ppo_zip_unknown_pickled_entry_and_tensor_file_are_refused(tmp_path, payload):
    from padhoi.rl.checkpoint_io import load_ppo

    obj, _ = payload
    data = _sb3_data()
    data["env"] = {":type:": "<class 'x'>", ":serialized:": _serialized(obj)}
    evil = tmp_path / "entry.zip"
    _rewrite_zip(SIT_LATEST / "ppo.zip", evil, data)
    with pytest.raises(UnsafeDataError, match="refusing to unpickle the SB3 data entry 'env'") as info:
        load_ppo(evil, device="cpu")
    assert str(evil) in str(info.value)
    pth = tmp_path / "evil.pth"
    torch.save({"w": obj}, pth)
    evil = tmp_path / "tensor.zip"
    _rewrite_zip(SIT_LATEST / "ppo.zip", evil, members={"policy.pth": pth.read_bytes()})
    with pytest.raises(UnsafeDataError, match=REFUSED):
        load_ppo(evil, device="cpu")


# --------------------------------------------------------------------------- SMPL model files
def test_smpl_model_pickle_refuses_code(tmp_path, payload):
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.body.kinematic import load_body_model

    obj, _ = payload
    (tmp_path / "smplh").mkdir()
    (tmp_path / "smplh" / "SMPLH_NEUTRAL.pkl").write_bytes(pickle.dumps({"v_template": obj}, protocol=2))
    cfg = BodyConfig(backend="smplx", smplx_model_path=str(tmp_path), smplx_model_type="smplh")
    with pytest.raises(ValueError, match=REFUSED) as info:
        load_body_model(cfg)
    assert "SMPLH_NEUTRAL.pkl" in str(info.value)


def test_smpl_model_pickle_with_sparse_regressor_reads_as_data(tmp_path):
    """Official ``.pkl`` model files hold a scipy sparse ``J_regressor``: read as data (densified)."""
    import scipy.sparse as sp

    from padhoi.body.smplx_backend import read_model_file

    j = np.eye(3, 5)
    p = tmp_path / "SMPLH_NEUTRAL.pkl"
    p.write_bytes(
        pickle.dumps({"J_regressor": sp.csc_matrix(j), "f": np.zeros((1, 3), np.int64)}, protocol=2)
    )
    out = read_model_file(p)
    np.testing.assert_array_equal(out["J_regressor"], j)


# --------------------------------------------------------------------------- the legit files still load
@pytest.mark.parametrize("task", ["carry", "sit", "climb"])
def test_shipped_experts_load_and_act(task):
    from padhoi.rl.amp import load_discriminator
    from padhoi.rl.policy import ExpertPolicy

    pol = ExpertPolicy.load(EXPERTS / task / "policy.pt")
    act = pol.act(np.zeros((2, pol.obs_dim), np.float32))
    assert act.shape == (2, pol.act_dim) and np.all(np.abs(act) <= 1)
    disc = load_discriminator(EXPERTS / task / "disc.pt")
    assert disc.style_reward(np.zeros((3, disc.dim), np.float32)).shape == (3,)


def test_shipped_retargeter_loads():
    from padhoi.retarget.modeling_retarget import load_model

    model, betas, offset = load_model(REPO / "padhoi" / "assets" / "retargeter")
    assert isinstance(betas, np.ndarray) and offset.shape == (3,) and not model.training


def test_new_expert_files_hold_no_numpy(tmp_path):
    """Files padhoi writes now load with plain ``torch.load(weights_only=True)`` (no allow-list needed)."""
    from padhoi.rl.policy import ExpertPolicy

    pol = ExpertPolicy.load(EXPERTS / "sit" / "policy.pt")
    pol.save(tmp_path / "policy.pt")
    import zipfile

    with zipfile.ZipFile(tmp_path / "policy.pt") as zf:  # the pickle inside names no numpy global at all
        pkl = next(zf.read(n) for n in zf.namelist() if n.endswith("data.pkl"))
    assert b"numpy" not in pkl
    d = torch.load(tmp_path / "policy.pt", map_location="cpu", weights_only=True)
    assert isinstance(d["obs_mean"], torch.Tensor)
    again = ExpertPolicy.load(tmp_path / "policy.pt")
    obs = np.random.default_rng(0).normal(size=(4, pol.obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(again.act(obs), pol.act(obs))


def test_legacy_vecnormalize_and_json_round_trip(tmp_path):
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from padhoi.rl.checkpoint_io import NORMALISER_FILE, NormaliserStats, read_normaliser, write_normaliser

    class _Env(gym.Env):  # any Box env: SB3 pickles the VecNormalize itself (the legacy format)
        observation_space = gym.spaces.Box(-1.0, 1.0, (5,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

        def reset(self, *, seed=None, options=None):
            return np.zeros(5, np.float32), {}

        def step(self, action):
            return np.zeros(5, np.float32), 0.0, False, False, {}

    ref = VecNormalize(DummyVecEnv([_Env]), clip_obs=7.0, gamma=0.97)
    ref.obs_rms.update(np.random.default_rng(0).normal(size=(64, 5)))
    old = tmp_path / "old"
    old.mkdir()
    ref.save(str(old / "vecnormalize.pkl"))  # SB3's own writer: a pickle of the object (what older runs left)
    legacy = read_normaliser(old)  # read as data through the restricted unpickler
    np.testing.assert_array_equal(legacy.obs_mean, ref.obs_rms.mean)
    np.testing.assert_array_equal(legacy.obs_var, ref.obs_rms.var)
    assert (legacy.obs_count, legacy.clip_obs, legacy.gamma) == (ref.obs_rms.count, ref.clip_obs, ref.gamma)
    venv = types.SimpleNamespace(
        obs_rms=legacy.obs_rms(),
        ret_rms=types.SimpleNamespace(mean=0.5, var=2.0, count=7.0),
        clip_obs=5.0,
        clip_reward=10.0,
        gamma=0.95,
        epsilon=1e-8,
        norm_obs=True,
        norm_reward=False,
    )
    write_normaliser(venv, tmp_path)
    back = read_normaliser(tmp_path)
    np.testing.assert_array_equal(back.obs_mean, legacy.obs_mean)
    raw = NormaliserStats.from_mapping(json.loads((tmp_path / NORMALISER_FILE).read_text()), "x")
    np.testing.assert_array_equal(raw.obs_var, back.obs_var)
    assert (back.clip_obs, back.gamma, back.ret_count) == (5.0, 0.95, 7.0)


def test_committed_checkpoint_exports_an_expert(tmp_path):
    """A legacy training checkpoint (ppo.zip + vecnormalize.pkl + amp.pt) exports through the data-only path."""
    from padhoi.rl.policy import ExpertPolicy
    from padhoi.rl.training_checkpoint import export_checkpoint

    folder = tmp_path / "latest"
    shutil.copytree(SIT_LATEST, folder)
    export_checkpoint(folder)
    pol = ExpertPolicy.load(folder / "policy.pt")
    assert (pol.obs_dim, pol.act_dim) == (262, 32) and (folder / "disc.pt").exists()


# --------------------------------------------------------------------------- motion plausibility
def _deepmimic(p: Path, dt: float = 1 / 30, root_x: float = 0.0, frames: int = 3) -> Path:
    from padhoi.motion.deepmimic_loader import DEEPMIMIC_LAYOUT

    row = [dt, root_x, 0.85, 0.0, 1.0, 0.0, 0.0, 0.0]
    for _, n in DEEPMIMIC_LAYOUT:
        row += [1.0, 0.0, 0.0, 0.0] if n == 4 else [0.0]
    rows = [list(row) for _ in range(frames)]
    assert len(rows[0]) == 44
    p.write_text(json.dumps({"Loop": "none", "Frames": rows}))
    return p


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"dt": 5.0}, r"Frames\[:, 0\] \(dt\)"),
        ({"dt": 1e-4}, r"Frames\[:, 0\] \(dt\)"),
        ({"root_x": 5000.0}, r"Frames\[:, 1:4\] \(root position\).*1000 m"),
        ({"root_x": float("nan")}, "NaN"),
    ],
)
def test_deepmimic_implausible_is_refused(tmp_path, kwargs, field):
    from padhoi.motion.deepmimic_loader import load_deepmimic_file

    p = tmp_path / "humanoid3d_bad.txt"
    _deepmimic(p, **kwargs)
    with pytest.raises(MotionRecordError, match=field) as info:
        load_deepmimic_file(p)
    assert str(info.value).startswith(str(p))


def test_deepmimic_plausible_still_loads(tmp_path):
    from padhoi.motion.deepmimic_loader import load_deepmimic_file

    assert load_deepmimic_file(_deepmimic(tmp_path / "humanoid3d_ok.txt")).num_frames == 3


@pytest.mark.parametrize(
    ("fps", "trans", "frames", "field"),
    [
        (1e5, 0.0, 4, "'mocap_framerate' is 100000 frames/s, outside"),
        (0.5, 0.0, 4, "'mocap_framerate' is 0.5 frames/s, outside"),
        (60.0, 2000.0, 4, "'trans' has .position. up to 2000 m"),
        (1.0, 0.0, 3602, "duration 3601.0 s exceeds"),
    ],
)
def test_amass_implausible_is_refused(tmp_path, fps, trans, frames, field):
    from padhoi.motion.smpl_param_loaders import load_amass_npz

    p = tmp_path / "clip.npz"
    np.savez(
        p, poses=np.zeros((frames, 156)), trans=np.full((frames, 3), trans), mocap_framerate=np.array(fps)
    )
    with pytest.raises(MotionRecordError, match=field) as info:
        load_amass_npz(p)
    assert str(info.value).startswith(str(p))


def test_climb_and_omomo_non_finite_are_refused(tmp_path):
    from padhoi.motion.holosoma_loaders import CLIMB_JOINTS, load_climb_file
    from padhoi.motion.smpl_param_loaders import load_omomo_joblib

    a = np.zeros((4, len(CLIMB_JOINTS), 3))
    a[2, 5, 1] = np.inf
    np.save(tmp_path / "c.npy", a)
    with pytest.raises(MotionRecordError, match="'joint positions' contains NaN/inf"):
        load_climb_file(tmp_path / "c.npy")
    t = 3
    seq = {
        "seq_name": "sub1_box_000",
        "trans": np.full((t, 3), 1e4),
        "root_orient": np.zeros((t, 3)),
        "pose_body": np.zeros((t, 63)),
        "betas": np.zeros(16),
        "trans2joint": np.zeros(3),
        "obj_trans": np.zeros((t, 3)),
        "obj_rot": np.tile(np.eye(3), (t, 1, 1)),
    }
    joblib.dump({0: seq}, tmp_path / "o.p")
    with pytest.raises(MotionRecordError, match=r"\[sub1_box_000\]: 'trans' has \|position\|"):
        load_omomo_joblib(tmp_path / "o.p")


def test_frame_count_limit():
    from padhoi.motion.record import MAX_FRAMES, check_plausible

    with pytest.raises(MotionRecordError, match="frames exceed the limit"):
        check_plausible("x.npz", fps=1000.0, frames=MAX_FRAMES + 1)
    check_plausible("x.npz", fps=30.0, frames=1000)
