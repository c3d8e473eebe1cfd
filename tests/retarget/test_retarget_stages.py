"""body_shape and retargeter stages end to end on synthetic MotionRecords (tiny body, seconds)."""

import json

import numpy as np
from retarget_fixtures import synthetic_motion

from padhoi.geometry.rotations import matrix_to_quat
from padhoi.motion.record import MotionRecord, write_records
from padhoi.retarget import stage as S
from padhoi.retarget.configuration_retarget import BodyShapeConfig, CoarseModelConfig, RetargeterTrainConfig
from padhoi.retarget.shape import load_shape
from padhoi.stage import StageContext


def _records(n=3):
    out = []
    for i in range(n):
        pelvis, root, local = synthetic_motion(50, i)
        out.append(
            MotionRecord(
                name=f"clip{i}",
                fps=30.0,
                skeleton="smpl22",
                root_trans=pelvis,
                root_rot=matrix_to_quat(root),
                local_rot=matrix_to_quat(local),
            )
        )
    return out


def test_body_shape_and_retargeter_stages(tiny_body, tmp_path, monkeypatch):
    from padhoi.body.configuration_body import BodyConfig

    monkeypatch.setattr(
        S, "_body", lambda ctx: (tiny_body, BodyConfig(backend="smplx", smplx_model_path="unused"))
    )
    shape_dir = tmp_path / "body_shape"
    shape_dir.mkdir()
    figs = S.BODY_SHAPE_STAGE.run(
        StageContext(config=BodyShapeConfig(iterations=50), inputs={}, out_dir=shape_dir)
    )
    assert (shape_dir / "betas.npy").exists() and figs["loss_final"] <= figs["loss_initial"]
    motions = tmp_path / "motions"
    write_records(motions / "records", _records())
    out = tmp_path / "retargeter"
    out.mkdir()
    cfg = RetargeterTrainConfig(
        model=CoarseModelConfig(embed_dim=32, num_heads=4, ff_dim=64, num_layers=1),
        steps=20,
        batch_size=16,
        lr=1e-3,
        log_every=5,
        checkpoint_every=10,
        checkpoint_dir=str(tmp_path / "ck"),
    )
    ctx = StageContext(
        config=cfg,
        inputs={"motions": motions, "body_shape": shape_dir},
        out_dir=out,
        upstream_keys={"motions": "a", "body_shape": "b"},
    )
    figs = S.RETARGETER_STAGE.run(ctx)
    assert figs["train_clips"] == 2 and figs["steps"] == 20 and figs["heldout_mpjpe_cm"] > 0
    # mirror (+1 per clip) and two time warps (+2 per base clip) and two perturbed copies (+2 per base clip)
    assert figs["augmented_clips"] == 2 * 2 * (1 + 2 + 2)
    assert json.loads((out / "holdout.json").read_text())["held_out"] == ["clip2"]
    assert len(json.loads((out / "loss_curve.json").read_text())) == 4
    # second run of the same stage resumes from the persistent checkpoint
    out2 = tmp_path / "retargeter2"
    out2.mkdir()
    figs2 = S.RETARGETER_STAGE.run(
        StageContext(
            config=cfg.model_copy(update={"steps": 25}),
            inputs=ctx.inputs,
            out_dir=out2,
            upstream_keys=ctx.upstream_keys,
        )
    )
    assert figs2["resumed_from_step"] == 20 and figs2["steps"] == 25
    assert np.isfinite(figs2["final_loss"])


def test_cli_app_registered():
    from typer.testing import CliRunner

    from padhoi.retarget.cli import app

    res = CliRunner().invoke(app, ["retarget", "--help"])
    assert res.exit_code == 0 and "--retargeter" in res.output


def test_retargeter_uses_shipped_model_only_when_recipe_and_data_match(tiny_body, tmp_path, monkeypatch):
    import torch

    from padhoi.body.configuration_body import BodyConfig
    from padhoi.retarget.modeling_retarget import load_model
    from padhoi.retarget.shipped import config_hash, shipped_files, write_shipped

    monkeypatch.setattr(
        S, "_body", lambda ctx: (tiny_body, BodyConfig(backend="smplx", smplx_model_path="unused"))
    )
    shape_dir = tmp_path / "body_shape"
    shape_dir.mkdir()
    S.BODY_SHAPE_STAGE.run(StageContext(config=BodyShapeConfig(iterations=20), inputs={}, out_dir=shape_dir))
    motions = tmp_path / "motions"
    write_records(motions / "records", _records())
    asset = tmp_path / "asset"
    cfg = RetargeterTrainConfig(
        model=CoarseModelConfig(embed_dim=32, num_heads=4, ff_dim=64, num_layers=1),
        steps=10,
        batch_size=8,
        lr=1e-3,
        log_every=5,
        checkpoint_every=10,
        checkpoint_dir=str(tmp_path / "ck"),
        use_shipped=True,
        shipped_dir=str(asset),
    )
    inputs = {"motions": motions, "body_shape": shape_dir}

    def run(c, name):
        out = tmp_path / name
        out.mkdir()
        return S.RETARGETER_STAGE.run(
            StageContext(
                config=c, inputs=inputs, out_dir=out, upstream_keys={"motions": "a", "body_shape": "b"}
            )
        ), out

    figs, out = run(cfg, "first")
    assert figs["source"] == "train" and "lacks" in figs["shipped_reason"] and shipped_files(cfg) == []
    curve = json.loads((out / "loss_curve.json").read_text())
    betas, _ = load_shape(shape_dir)
    write_shipped(out / "model.pt", curve, asset, cfg, figs["data_fingerprint"], betas, {"command": "test"})
    assert [p.name for p in shipped_files(cfg)] == ["model.pt", "manifest.json", "loss_curve.json"]
    assert shipped_files(cfg.model_copy(update={"use_shipped": False})) == []
    # same recipe (bookkeeping fields may differ), same data: the shipped weights, no training
    same = cfg.model_copy(update={"checkpoint_dir": str(tmp_path / "ck2"), "num_threads": 2})
    assert config_hash(same) == config_hash(cfg)
    figs2, out2 = run(same, "second")
    assert figs2["source"] == "shipped" and figs2["steps"] == 10 and figs2["train_seconds"] == 0.0
    a, b = load_model(out)[0].state_dict(), load_model(out2)[0].state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not (tmp_path / "ck2").exists()  # nothing was trained
    # a different recipe trains
    figs3, _ = run(cfg.model_copy(update={"steps": 12}), "third")
    assert figs3["source"] == "train" and "config hash" in figs3["shipped_reason"] and figs3["steps"] == 12
    # different training data trains
    write_records(motions / "records", _records(4))
    figs4, _ = run(cfg.model_copy(update={"checkpoint_dir": str(tmp_path / "ck4")}), "fourth")
    assert figs4["source"] == "train" and "fingerprint" in figs4["shipped_reason"]
    # a fitted shape within BETAS_ATOL of the shipped one still matches; one beyond it trains
    from padhoi.retarget.shipped import BETAS_ATOL, match_shipped

    assert match_shipped(cfg, figs["data_fingerprint"], betas + 0.5 * BETAS_ATOL)[1] == "match"
    root, why = match_shipped(cfg, figs["data_fingerprint"], betas + 2 * BETAS_ATOL)
    assert root is None and "betas differ" in why
