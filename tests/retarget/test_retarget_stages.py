"""body_shape and retargeter stages end to end on synthetic MotionRecords (tiny body, seconds)."""

import json

import numpy as np

from retarget_fixtures import synthetic_motion
from padhoi.geometry.rotations import matrix_to_quat
from padhoi.motion.record import MotionRecord, write_records
from padhoi.retarget import stage as S
from padhoi.retarget.configuration_retarget import BodyShapeConfig, CoarseModelConfig, RetargeterTrainConfig
from padhoi.stage import StageContext


def _records(n=3):
    out = []
    for i in range(n):
        pelvis, root, local = synthetic_motion(50, i)
        out.append(MotionRecord(name=f"clip{i}", fps=30.0, skeleton="smpl22", root_trans=pelvis,
                                root_rot=matrix_to_quat(root), local_rot=matrix_to_quat(local)))
    return out


def test_body_shape_and_retargeter_stages(tiny_body, tmp_path, monkeypatch):
    from padhoi.body.configuration_body import BodyConfig

    monkeypatch.setattr(S, "_body", lambda ctx: (tiny_body, BodyConfig(backend="smplx", smplx_model_path="unused")))
    shape_dir = tmp_path / "body_shape"
    shape_dir.mkdir()
    figs = S.BODY_SHAPE_STAGE.run(StageContext(config=BodyShapeConfig(iterations=50), inputs={}, out_dir=shape_dir))
    assert (shape_dir / "betas.npy").exists() and figs["loss_final"] <= figs["loss_initial"]
    motions = tmp_path / "motions"
    write_records(motions / "records", _records())
    out = tmp_path / "retargeter"
    out.mkdir()
    cfg = RetargeterTrainConfig(model=CoarseModelConfig(embed_dim=32, num_heads=4, ff_dim=64, num_layers=1), steps=20,
                                batch_size=16, lr=1e-3, log_every=5, checkpoint_every=10, checkpoint_dir=str(tmp_path / "ck"))
    ctx = StageContext(config=cfg, inputs={"motions": motions, "body_shape": shape_dir}, out_dir=out,
                       upstream_keys={"motions": "a", "body_shape": "b"})
    figs = S.RETARGETER_STAGE.run(ctx)
    assert figs["train_clips"] == 2 and figs["steps"] == 20 and figs["heldout_mpjpe_cm"] > 0
    # mirror (+1 per clip) and two time warps (+2 per base clip) and two perturbed copies (+2 per base clip)
    assert figs["augmented_clips"] == 2 * 2 * (1 + 2 + 2)
    assert json.loads((out / "holdout.json").read_text())["held_out"] == ["clip2"]
    assert len(json.loads((out / "loss_curve.json").read_text())) == 4
    # second run of the same stage resumes from the persistent checkpoint
    out2 = tmp_path / "retargeter2"
    out2.mkdir()
    figs2 = S.RETARGETER_STAGE.run(StageContext(config=cfg.model_copy(update={"steps": 25}), inputs=ctx.inputs, out_dir=out2,
                                                upstream_keys=ctx.upstream_keys))
    assert figs2["resumed_from_step"] == 20 and figs2["steps"] == 25
    assert np.isfinite(figs2["final_loss"])


def test_cli_app_registered():
    from typer.testing import CliRunner

    from padhoi.retarget.cli import app

    res = CliRunner().invoke(app, ["retarget", "--help"])
    assert res.exit_code == 0 and "--retargeter" in res.output
