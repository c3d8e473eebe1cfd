"""CLI of the retargeting component (mounted by the lead as ``padhoi retarget``: ``padhoi retarget retarget|ship``;
the former mount ``padhoi eval`` is a deprecated alias).

``python -m typer padhoi.retarget.cli run retarget --motions DIR --retargeter DIR --body-shape DIR --objects DIR --out DIR``
"""

from __future__ import annotations

from pathlib import Path

import typer

from padhoi.artifacts import artifact_option

app = typer.Typer(help="Coarse-to-fine retargeting tools.", no_args_is_help=True)


@app.command("retarget")
def retarget_quality(
    motions: Path = artifact_option("motions", "motions artifact (MotionRecords, smpl22)"),
    retargeter: Path = artifact_option("retargeter", "retargeter artifact (model.pt, holdout.json)"),
    body_shape: Path = artifact_option("body_shape", "body_shape artifact (betas.npy)"),
    objects: Path = artifact_option("objects", "objects artifact (catalog.json)"),
    out: Path = typer.Option(Path("retarget_eval"), help="output folder for retarget_quality.md/.json"),
    body_backend: str = typer.Option("anny", help="body backend: anny or smplx"),
    smplx_model_path: str | None = typer.Option(None, help="official model folder when --body-backend smplx"),
    refine_iters: int | None = typer.Option(
        None, help="override phase-2 refinement iterations (phase 1 = half)"
    ),
    max_episodes: int = typer.Option(8, help="held-out episodes evaluated"),
) -> None:
    """Write the Mapping+IK / Coarse / Coarse+Refine quality table (Markdown + JSON) into ``--out``."""
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.retarget.configuration_retarget import RefineConfig, RetargetEvalConfig
    from padhoi.retarget.stage import run_retarget_eval
    from padhoi.stage import StageContext

    refine = (
        RefineConfig()
        if refine_iters is None
        else RefineConfig(iters_contact=refine_iters, iters_no_contact=refine_iters // 2)
    )
    body = BodyConfig(backend=body_backend, smplx_model_path=smplx_model_path)
    out.mkdir(parents=True, exist_ok=True)
    ctx = StageContext(
        config=RetargetEvalConfig(max_episodes=max_episodes),
        out_dir=out,
        inputs={"motions": motions, "retargeter": retargeter, "body_shape": body_shape, "objects": objects},
        shared={"body": body, "refine": refine},
    )
    figures = run_retarget_eval(ctx)
    typer.echo((out / "retarget_quality.md").read_text())
    typer.echo(f"{len(figures)} figures written to {out}")


@app.command("ship")
def ship_retargeter(
    motions: Path = artifact_option("motions", "motions artifact of the profile"),
    body_shape: Path = artifact_option("body_shape", "body_shape artifact of the profile"),
    config: str = typer.Option("smoke", help="profile whose [retargeter] recipe is trained"),
    set_: list[str] = typer.Option(
        [], "--set", help="config override, e.g. retargeter.steps=5000 (repeatable)"
    ),
    out: Path = typer.Option(
        Path(__file__).resolve().parent.parent / "assets" / "retargeter", help="asset folder to write"
    ),
    eval_every: int = typer.Option(
        500, help="steps between held-out MPJPE evaluations (training resumes in blocks)"
    ),
) -> None:
    """Train the profile's coarse retargeter recipe and ship it (weights + manifest) for ``use_shipped``."""
    import sys

    from padhoi.pipeline import load_config
    from padhoi.retarget.shipped import train_and_ship

    man = train_and_ship(
        load_config(config, list(set_)),
        motions,
        body_shape,
        out,
        eval_every,
        command=" ".join(sys.argv),
        progress=lambda r: typer.echo(str(r)),
    )
    typer.echo(
        f"shipped {out}: steps {man['steps']}, held-out MPJPE {man['heldout_mpjpe_cm']:.2f} cm, config hash {man['config_hash']}"
    )
