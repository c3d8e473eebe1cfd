import json

import numpy as np
import pytest
from diffusion_fixtures import tiny_config

from padhoi.diffusion.long_horizon import (
    LongHorizonPlan,
    condition_errors,
    features_to_smpl_params,
    generate_long_horizon,
    window_starts,
)
from padhoi.diffusion.train import load_trained, start_template, train_diffusion
from padhoi.geometry.rotations import quat_to_matrix


def test_tiny_train_lowers_loss_and_resumes(tmp_path, synthetic_dataset, hash_text):
    ckpt = tmp_path / "ckpt"
    r1 = train_diffusion(
        tiny_config(steps=40), synthetic_dataset, tmp_path / "a", hash_text, checkpoint_dir=ckpt
    )
    losses = json.loads((tmp_path / "a" / "losses.json").read_text())["losses"]
    assert r1.steps == 40 and r1.resumed_from == 0
    assert losses[-1][1] < 0.8 * losses[0][1]
    assert (tmp_path / "a" / "loss_curve.png").stat().st_size > 1000
    r2 = train_diffusion(
        tiny_config(steps=50), synthetic_dataset, tmp_path / "b", hash_text, checkpoint_dir=ckpt
    )
    assert r2.resumed_from == 40 and r2.steps == 50
    losses2 = json.loads((tmp_path / "b" / "losses.json").read_text())["losses"]
    assert [s for s, _ in losses2][: len(losses)] == [s for s, _ in losses] and losses2[-1][0] == 50
    # resuming a finished checkpoint trains nothing; its figures stay JSON/hash-safe (no NaN steps/s)
    r3 = train_diffusion(
        tiny_config(steps=50), synthetic_dataset, tmp_path / "d", hash_text, checkpoint_dir=ckpt
    )
    assert r3.resumed_from == 50 and r3.steps == 50 and r3.steps_per_second is None
    from storage.hashing import canonical_json

    canonical_json({"steps_per_second": r3.steps_per_second, "final_loss": r3.final_loss})
    with pytest.raises(RuntimeError, match="different configuration"):
        train_diffusion(
            tiny_config(steps=60, lr=1e-4), synthetic_dataset, tmp_path / "c", hash_text, checkpoint_dir=ckpt
        )


def test_long_horizon_stitching_continuity(tmp_path, synthetic_dataset, hash_text):
    train_diffusion(tiny_config(steps=30), synthetic_dataset, tmp_path / "m", hash_text)
    trained = load_trained(tmp_path / "m", device="cpu")
    trained.text._encoder = hash_text.encoder  # no model load in tests
    frames = 80  # window 32, overlap 4 -> starts 0, 28, 56 (3 windows)
    assert window_starts(frames, 32, 4) == [0, 28, 56]
    start = synthetic_dataset[0]["motion"][0, :216]
    plan = LongHorizonPlan(
        frames=frames,
        start_frame=start,
        waypoint_frames=np.array([40]),
        waypoint_xy=np.array([[1.0, 0.5]]),
        final_object_xyz=np.array([2.0, 0.0, 0.1]),
        texts=["a", "b", "c"],
        bps=synthetic_dataset[0]["bps"],
    )

    def generate(inpaint: bool):
        return generate_long_horizon(
            trained.sampler,
            trained.text.encode,
            plan,
            overlap=4,
            method="ddim",
            steps=4,
            seed=1,
            boundaries="fixed",
            inpaint=inpaint,
        )

    res = generate(True)
    assert res.features.shape == (frames, 216) and np.isfinite(res.features).all()
    assert res.starts == [0, 28, 56] and res.texts == ["a", "b", "c"]
    np.testing.assert_allclose(res.features[0], start, atol=1e-5)  # start state honoured
    np.testing.assert_allclose(res.features[-1, :3], [2.0, 0.0, 0.1], atol=1e-5)  # final object xyz honoured
    np.testing.assert_allclose(res.features[40, :2], [1.0, 0.5], atol=1e-5)  # waypoint is a hard constraint
    # overlap frames are hard constraints: the seam transition is no bigger than the within-window maximum
    assert res.boundary_jump <= res.within_max + 1e-6
    params = features_to_smpl_params(res.features)
    assert params["local_rot"].shape == (frames, 21, 4) and params["root_rot"].shape == (frames, 4)
    free = generate(False)
    errors = condition_errors(free.features[:, :3], plan)  # conditions are model inputs: measured, not pasted
    assert errors["end_error_m"] > 1e-3
    assert errors["end_error_m"] == pytest.approx(
        float(np.linalg.norm(free.features[-1, :3] - [2.0, 0.0, 0.1]))
    )

    # local rotations recompose to the stored global rotations
    from padhoi.dataset.features import global_rotations

    g = global_rotations(
        quat_to_matrix(params["root_rot"].astype(np.float64)),
        quat_to_matrix(params["local_rot"].astype(np.float64)),
    )
    np.testing.assert_allclose(g, params["global_rot"], atol=1e-4)


def test_start_template_is_an_episode_start(synthetic_dataset):
    items = [dict(synthetic_dataset[i], start=s) for i, s in enumerate((30, 60, 0, 0))]
    template = start_template(items)
    np.testing.assert_array_equal(template["frame0"], items[2]["motion"][0])  # first window with start == 0
    assert template["text"] == items[2]["text"] and template["object_id"] == items[2]["object_id"]
    np.testing.assert_array_equal(
        start_template(items[:2])["frame0"], items[0]["motion"][0]
    )  # none starts: item 0
