"""retarget + refine stage functions end to end on a tiny synthetic rollout (tiny body, one box)."""

import json

import numpy as np
import pytest
from retarget_fixtures import synthetic_motion

from padhoi.retarget import stage as S
from padhoi.retarget.configuration_retarget import CoarseModelConfig, RefineConfig, RetargetApplyConfig
from padhoi.stage import StageContext

FRAMES = 24


@pytest.fixture(scope="module")
def artifacts(tiny_body, tmp_path_factory):
    """Folders shaped like the upstream artifacts: rollouts, objects, body_shape, retargeter."""
    import torch

    from padhoi.objects import ObjectsConfig, build_library, write_library
    from padhoi.retarget.apply import coarse_retarget
    from padhoi.retarget.modeling_retarget import CoarseRetargeter, save_model
    from padhoi.retarget.paired import Clip, humanoid_playback
    from padhoi.sim.episode import EpisodeRecord, write_episodes

    root = tmp_path_factory.mktemp("retarget_e2e")
    cfg = ObjectsConfig(
        boxes={"count": 1},
        tables={"count": 0},
        chairs={"count": 0},
        platforms={"count": 0},
        include_omomo_largebox=False,
        bps_points=64,
        bps_surface_samples=512,
    )
    library = build_library(cfg)
    write_library(library, root / "objects")
    box = library.ids[0]
    betas = np.zeros(tiny_body.num_betas, np.float32)
    (root / "body_shape").mkdir()
    np.save(root / "body_shape" / "betas.npy", betas)
    np.save(root / "body_shape" / "pelvis_offset.npy", np.zeros(3, np.float32))
    torch.manual_seed(0)
    model = CoarseRetargeter(CoarseModelConfig(embed_dim=32, num_heads=4, ff_dim=64, num_layers=1))
    (root / "retargeter").mkdir()
    save_model(model, root / "retargeter" / "model.pt", betas, np.zeros(3))
    episodes = []
    for i in range(2):
        clip = Clip(f"e{i}", 30.0, *synthetic_motion(FRAMES, i))
        _, _, pos, quat = humanoid_playback(clip, tiny_body, betas)
        hand = coarse_retarget(model.eval(), tiny_body, betas, np.zeros(3), pos, quat, 30.0).joints.numpy()[
            :, 22
        ]
        half = library[box].extents[2] / 2
        obj_pos = hand + np.array(
            [0.0, 0.0, -half + 0.01]
        )  # box top 1 cm above the coarse left hand joint: it sinks in
        contacts = np.zeros((FRAMES, 2), bool)
        contacts[6:18, 0] = True
        z = np.zeros((FRAMES, 15, 3))
        episodes.append(
            EpisodeRecord(
                pos,
                quat,
                z,
                z,
                np.zeros((FRAMES, 28)),
                obj_pos,
                np.tile([1.0, 0, 0, 0], (FRAMES, 1)),
                contacts,
                task="carry",
                object_id=box,
                text="carry the box",
                seed=i,
            )
        )
    write_episodes(root / "rollouts", episodes, episodes_per_chunk=1)
    return root


def test_retarget_then_refine_stages(tiny_body, artifacts, tmp_path, monkeypatch):
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.motion.record import read_records

    monkeypatch.setattr(
        S, "_body", lambda ctx: (tiny_body, BodyConfig(backend="smplx", smplx_model_path="unused"))
    )
    up = {k: artifacts / k for k in ("rollouts", "objects", "body_shape", "retargeter")}
    out = tmp_path / "retarget"
    out.mkdir()
    figs = S.RETARGET_STAGE.run(StageContext(config=RetargetApplyConfig(), inputs=up, out_dir=out))
    assert figs["episodes"] == 2 and figs["frames"] == 2 * FRAMES
    assert 0 <= figs["C_F1"] <= 1 and figs["P_hand_cm"] >= 0
    coarse = read_records(out / "records")
    assert [r.skeleton for r in coarse] == ["smpl22", "smpl22"] and coarse[0].joints.shape == (FRAMES, 24, 3)
    assert coarse[0].contacts[6:18, 0].all() and coarse[0].source == "sim"

    refined_dir = tmp_path / "refine"
    refined_dir.mkdir()
    cfg = RefineConfig(iters_no_contact=10, iters_contact=20, max_episodes=1)
    figs = S.REFINE_STAGE.run(StageContext(config=cfg, inputs={"retarget": out, **up}, out_dir=refined_dir))
    assert figs["episodes"] == 1 and figs["seconds_per_episode"] > 0
    refined = read_records(refined_dir / "records")
    assert len(refined) == 1 and refined[0].meta["refine"]["frames"] == FRAMES
    # only the arm joints moved: legs, spine and head are untouched, the arms changed
    moved = np.abs(refined[0].joints - coarse[0].joints).max(-1).max(0)
    assert moved[[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 15]].max() < 1e-4  # float32 FK round-off only
    assert moved[[18, 20, 22]].max() > 1e-4
    assert figs["hand_pen_depth_mean_m_after"] <= figs["hand_pen_depth_mean_m_before"]
    summary = json.loads((refined_dir / "figures.json").read_text())
    assert summary["episodes"][0]["contact_frames"] > 0


def test_decode_frames_one_is_the_per_window_path_and_three_takes_each_windows_last_three():
    import torch

    from padhoi.retarget.modeling_retarget import CoarseRetargeter, predict_rotations, sliding_windows

    torch.manual_seed(0)
    model = CoarseRetargeter(CoarseModelConfig(embed_dim=32, num_heads=4, ff_dim=64, num_layers=1)).eval()
    t, w = 23, model.config.window
    feats = torch.randn(t, model.config.input_dim)
    with torch.no_grad():
        r6, p6 = model(sliding_windows(feats, w))  # every window, every supervised frame
    from padhoi.geometry.rotations import rot6d_to_matrix

    root1, local1 = predict_rotations(model, feats, batch_size=5, decode_frames=1)
    assert torch.allclose(root1, rot6d_to_matrix(r6[:, -1]), atol=1e-4)  # window t's last frame, for every t
    assert torch.allclose(local1, rot6d_to_matrix(p6[:, -1]), atol=1e-4)
    k = model.config.supervised_frames
    root3, local3 = predict_rotations(model, feats, batch_size=5, decode_frames=k)
    assert root3.shape == (t, 3, 3) and local3.shape == (t, 21, 3, 3)
    for frame in range(t):  # frame f comes from the window ending at the first end >= f, position f - end - 1
        end = min(e for e in range(t - 1, -1, -k) if e >= frame)
        assert torch.allclose(local3[frame], rot6d_to_matrix(p6[end, k - 1 - (end - frame)]), atol=1e-4)
    with pytest.raises(ValueError, match="decode_frames"):
        predict_rotations(model, feats, decode_frames=k + 1)
