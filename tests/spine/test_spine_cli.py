"""The padhoi CLI: stage runs, artifact maintenance, config errors, deployments."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from flows.cli import app

runner = CliRunner()


def test_stage_then_artifacts(toy_stages, toy_profile):
    prof = toy_profile()
    res = runner.invoke(app, ["stage", "b", "--config", prof])
    assert res.exit_code == 0, res.output
    assert "computed" in res.output
    res = runner.invoke(app, ["stage", "b", "--config", prof])
    assert res.exit_code == 0 and "reused" in res.output and "computed" not in res.output
    res = runner.invoke(app, ["artifacts", "ls", "--config", prof])
    assert res.exit_code == 0 and "b" in res.output
    res = runner.invoke(app, ["artifacts", "verify", "--config", prof])
    assert res.exit_code == 0 and "ok" in res.output
    # corrupt one file: verify exits 1 and names the file
    store_root = Path(prof).parent / "store"
    victim = next((store_root / "a").glob("*/a.json"))
    victim.write_text("{}")
    res = runner.invoke(app, ["artifacts", "verify", "--config", prof])
    assert res.exit_code == 1 and "a.json" in res.output
    res = runner.invoke(app, ["artifacts", "gc", "--dry-run", "--config", prof])
    assert res.exit_code == 0


def test_bad_override_fails_before_work(toy_stages, toy_profile):
    res = runner.invoke(app, ["stage", "a", "--config", toy_profile(), "--set", "runner.kindd=x"])
    assert res.exit_code == 2
    assert "runner.kindd" in res.output
    assert toy_stages["calls"]["a"] == 0


def test_serve_dry_run_builds_cron_deployment():
    res = runner.invoke(
        app, ["serve", "--config", "smoke", "--dry-run", "--set", "schedule.dataset_cron=0 5 * * 1"]
    )
    assert res.exit_code == 0, res.output
    flat = "".join(res.output.split())  # rich wraps long lines
    assert "dataset-regeneration" in flat and "schedule:05**1" in flat
    assert flat.count("profile'smoke'") == 2  # the cron deployment runs the profile serve was given
    pinned = runner.invoke(
        app, ["serve", "-c", "smoke", "--dry-run", "--set", "schedule.deployment_profile=default"]
    )
    assert "".join(pinned.output.split()).count("profile'default'") == 1  # unless pinned


def test_doctor_runs():
    res = runner.invoke(app, ["doctor"])
    text = " ".join(res.output.split())
    assert res.exit_code == 0 and "mujoco" in text and "renderer" in text
    assert (
        "'.[dask]'" in text or "prefect_dask │ yes" in text
    )  # pip hints printed literally, not eaten as markup


def test_retarget_mount_and_deprecated_eval_alias():
    top = runner.invoke(app, ["--help"])
    assert (
        top.exit_code == 0 and "retarget" in top.output and " eval " not in top.output
    )  # the alias is hidden
    res = runner.invoke(app, ["retarget", "retarget", "--help"])
    assert res.exit_code == 0 and "--retargeter" in res.output and "deprecated" not in res.output
    old = runner.invoke(
        app, ["eval", "retarget", "--help"]
    )  # the former mount still works, with a one-line note
    assert old.exit_code == 0 and "--retargeter" in old.output
    assert "'padhoi eval' is deprecated; use 'padhoi retarget'" in old.output
