"""The in-process stage runner (what `padhoi stage` uses): keys, reuse, invalidation."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from padhoi.pipeline import Pipeline, load_config


def test_reuse_and_invalidation(toy_stages, toy_profile):
    calls = toy_stages["calls"]
    cfg = load_config(toy_profile())
    pipe = Pipeline(cfg)
    first = pipe.run(["b", "p"])
    assert {k: r.status for k, r in first.items()} == {
        "a": "computed",
        "b": "computed",
        "c": "computed",
        "p": "computed",
    }
    assert first["p"].figures == {"parts": 3, "total": 5}
    again = Pipeline(cfg).run(["b", "p"])
    assert all(r.status == "reused" for r in again.values())
    assert calls == {"a": 1, "b": 1, "c": 1, "parts": 3}
    # a config change of `a` recomputes a and its descendant b only
    cfg2 = load_config(toy_profile(cron="0 4 * * 0"))
    third = Pipeline(cfg2).run(["b", "p"])
    assert {k: r.status for k, r in third.items()} == {
        "a": "computed",
        "b": "computed",
        "c": "reused",
        "p": "reused",
    }
    # editing a helper module listed in code_modules changes every key that lists it
    (toy_stages["helper_dir"] / "toy_helper.py").write_text("def factor():\n    return 3\n")
    fourth = Pipeline(cfg2).run(["c"])
    assert fourth["c"].status == "computed"


def test_failed_stage_publishes_nothing(toy_stages, toy_profile, monkeypatch):
    cfg = load_config(toy_profile())
    pipe = Pipeline(cfg)
    spec = toy_stages["stages"]["a"]

    def boom(ctx):
        (ctx.out_dir / "partial.bin").write_bytes(b"123")
        raise RuntimeError("simulated crash")

    monkeypatch.setitem(toy_stages["stages"], "a", type(spec)(**{**spec.__dict__, "run": boom}))
    with pytest.raises(RuntimeError):
        Pipeline(cfg).run(["a"])
    assert pipe.store.list() == []
    assert not any((Path(pipe.store.root) / ".staging").iterdir())


def test_deleted_artifact_recomputes(toy_stages, toy_profile):
    cfg = load_config(toy_profile())
    res = Pipeline(cfg).run(["a"])
    shutil.rmtree(Path(Pipeline(cfg).store.artifact_path("a", res["a"].ref.key)))
    assert Pipeline(cfg).run(["a"])["a"].status == "computed"


def test_external_input_file_changes_key(toy_stages, toy_profile, tmp_path, monkeypatch):
    """A stage's external input files (user meshes, mocap) are fingerprinted into its key."""
    data = tmp_path / "mesh.obj"
    data.write_text("v 0 0 0\n")
    spec = toy_stages["stages"]["a"]
    monkeypatch.setitem(
        toy_stages["stages"], "a", type(spec)(**{**spec.__dict__, "external_inputs": lambda cfg: [data]})
    )
    cfg = load_config(toy_profile())
    key1 = Pipeline(cfg).run(["a"])["a"].ref.key
    assert Pipeline(cfg).run(["a"])["a"].status == "reused"
    data.write_text("v 1 0 0\n")
    res = Pipeline(cfg).run(["a"])["a"]
    assert res.status == "computed" and res.ref.key != key1


def test_external_inputs_keyed_by_content_not_location(toy_stages, toy_profile, tmp_path, monkeypatch):
    a_dir, b_dir = tmp_path / "install_a", tmp_path / "install_b"
    for d in (a_dir, b_dir):
        d.mkdir()
        (d / "largebox.obj").write_text("v 0 0 0\n")
    spec = toy_stages["stages"]["a"]
    cfg = load_config(toy_profile())
    keys = []
    for d in (a_dir, b_dir):
        monkeypatch.setitem(
            toy_stages["stages"],
            "a",
            type(spec)(**{**spec.__dict__, "external_inputs": lambda c, d=d: [d / "largebox.obj"]}),
        )
        keys.append(Pipeline(cfg).plan("a", {}).key)
    assert keys[0] == keys[1]
