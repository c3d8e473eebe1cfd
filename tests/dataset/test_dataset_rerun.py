"""``padhoi viz dataset``: a built dataset's episodes logged to a Rerun ``.rrd`` and read back with Rerun's own reader
(entity paths per episode, skeleton frames = episode length and equal to the store's joints, object pose and mesh,
the text document, the per-episode blueprint tabs), object meshes found through the artifact store, and the errors."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner


@pytest.fixture
def dataset(tmp_path: Path, library_dir: Path) -> Path:
    """A dataset of 4 episodes (real and sim, three library objects) built against the real objects library."""
    from dataset_fixtures import make_record

    from padhoi.dataset.build import build_dataset
    from padhoi.dataset.configuration_dataset import ShardsConfig

    rng = np.random.default_rng(5)
    objs = ["box_000", "chair_000", "box_001", "box_000"]
    records = [
        make_record(rng, f"clip{i}", 40 + 7 * i, objs[i], source=["real", "sim"][i % 2]) for i in range(4)
    ]
    out = tmp_path / "shards"
    build_dataset(
        [("motions", "k", records)],
        library_dir,
        out,
        ShardsConfig(chunk_frames=32, shard_frames=64),
        sdf=None,
    )
    return out


def _chunks(path: Path) -> dict[str, list]:
    """Entity path -> chunks of the file's one recording."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    assert len(reader.recordings()) == 1
    out: dict[str, list] = {}
    for chunk in reader.stream().collect().stream():
        out.setdefault(chunk.entity_path, []).append(chunk)
    return out


def _column(chunks: list, name: str, static: bool = False) -> list:
    """Values of component column ``name`` over the (temporal or static) chunks, in frame order."""
    rows = []
    for c in chunks:
        if c.is_static != static or name not in c.to_record_batch().schema.names:
            continue
        rb = c.to_record_batch()
        frames = [0] * rb.num_rows if static else rb.column("frame").to_pylist()
        rows += list(zip(frames, rb.column(name).to_pylist(), strict=True))
    return [v for _, v in sorted(rows, key=lambda r: r[0])]


def test_rrd_holds_each_episode_with_its_frames_object_and_text(tmp_path, dataset, library_dir):
    pytest.importorskip("rerun")
    from padhoi.body.constants import SMPL_PARENTS
    from padhoi.dataset.store import HOIDataStore
    from padhoi.geometry.rotations import quat_to_matrix
    from padhoi.objects import load_library
    from padhoi.viz.rerun_browser import _CONTACT_RGBA, log_dataset

    ds = HOIDataStore(dataset)
    out = tmp_path / "browse.rrd"
    res = log_dataset(dataset, out, [3, 0, 2], objects=library_dir)
    assert [e["index"] for e in res["episodes"]] == [3, 0, 2]
    chunks = _chunks(out)
    rows = ds.episodes.to_pylist()
    lib = load_library(library_dir)
    for ep in res["episodes"]:
        i, root = ep["index"], "/" + ep["entity"]
        row = rows[i]
        assert root.startswith(f"/episodes/{i:04d}_") and ep["frames"] == row["length"]
        for sub in (
            "body/joints",
            "body/bones",
            "hands",
            "object",
            "object/mesh",
            "info",
            "signals/root_height_m",
        ):
            assert f"{root}/{sub}" in chunks, f"{root}/{sub} missing"
        arrays = ds.reader.read_episode(i)
        joints = _column(chunks[f"{root}/body/joints"], "Points3D:positions")
        assert len(joints) == row["length"]  # one skeleton per frame of the episode
        np.testing.assert_allclose(np.asarray(joints), arrays["joints"], atol=1e-5)
        bones = _column(chunks[f"{root}/body/bones"], "LineStrips3D:strips")
        assert len(bones) == row["length"] and {len(b) for b in bones} == {23}
        child_parent = arrays["joints"][:, [(k, SMPL_PARENTS[k]) for k in range(1, 24)]]  # (T, 23, 2, 3)
        np.testing.assert_allclose(np.asarray(bones), child_parent, atol=1e-5)  # joint -> its parent
        quat = np.asarray(_column(chunks[f"{root}/object"], "Transform3D:quaternion"))[:, 0]  # xyzw
        trans = np.asarray(_column(chunks[f"{root}/object"], "Transform3D:translation"))[:, 0]
        np.testing.assert_allclose(quat_to_matrix(quat[:, [3, 0, 1, 2]]), arrays["obj_rot"], atol=1e-4)
        np.testing.assert_allclose(trans, arrays["obj_trans"], atol=1e-5)
        (verts,) = _column(chunks[f"{root}/object/mesh"], "Mesh3D:vertex_positions", static=True)
        assert len(verts) == len(lib[row["object_id"]].mesh.vertices)
        hands = np.asarray(_column(chunks[f"{root}/hands"], "Points3D:colors"))  # (T, 2) packed 0xRRGGBBAA
        green = int.from_bytes(bytes(_CONTACT_RGBA), "big")
        assert hands.shape == (row["length"], 2) and 0 < (hands == green).sum() < hands.size
        assert np.array_equal(hands == green, arrays["contacts"][:, :2] > 0)
        (text,) = _column(chunks[f"{root}/info"], "TextDocument:text", static=True)[0]
        assert row["text"] in text and row["episode_id"] in text and row["split"] in text
        height = _column(chunks[f"{root}/signals/root_height_m"], "Scalars:scalars")
        np.testing.assert_allclose(np.ravel(height), arrays["root_trans"][:, 2], atol=1e-5)
    assert not any(p.startswith("/episodes/0001_") for p in chunks)  # episode 1 was not asked for
    from rerun.chunk import RrdReader

    reader = RrdReader(out)
    origins = set()
    for c in reader.stream(store=reader.blueprints()[0]).collect().stream():
        rb = c.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            for kind, origin in zip(
                rb.column("ViewBlueprint:class_identifier").to_pylist(),
                rb.column("ViewBlueprint:space_origin").to_pylist(),
                strict=True,
            ):
                if "3D" in str(kind):
                    origins.add(origin[0] if isinstance(origin, list) else origin)
    assert origins == {"/" + e["entity"] for e in res["episodes"]}  # one 3D tab per episode


def test_meshes_come_from_the_upstream_objects_artifact_else_bps_points(tmp_path, dataset, library_dir):
    pytest.importorskip("rerun")
    from padhoi.viz.rerun_browser import log_dataset

    res = log_dataset(
        dataset, tmp_path / "bps.rrd", max_episodes=1
    )  # not in a store: the dataset's BPS points
    chunks = _chunks(tmp_path / "bps.rrd")
    root = "/" + res["episodes"][0]["entity"]
    assert res["episodes"][0]["object_geometry"] == "bps_points"
    (surface,) = _column(chunks[f"{root}/object/surface"], "Points3D:positions", static=True)
    assert len(surface) == 1024
    assert f"{root}/object/mesh" not in chunks and len(res["episodes"]) == 1

    store = tmp_path / "store"  # the same dataset as an artifact beside its objects artifact
    shutil.copytree(library_dir, store / "objects" / "okey")
    shutil.copytree(dataset, store / "shards" / "skey")
    (store / "shards" / "skey" / "manifest.json").write_text(json.dumps({"upstream": {"objects": "okey"}}))
    res = log_dataset(store / "shards" / "skey", tmp_path / "mesh.rrd", [0])
    assert res["episodes"][0]["object_geometry"] == "mesh"
    assert f"{root}/object/mesh" in _chunks(tmp_path / "mesh.rrd")


def test_cli_writes_the_file_and_refuses_a_bad_selection(tmp_path, dataset, monkeypatch):
    from flows.cli import app

    runner = CliRunner()
    bad = runner.invoke(
        app, ["viz", "dataset", str(dataset), "--episodes", "0,9", "--out", str(tmp_path / "x.rrd")]
    )
    assert bad.exit_code == 2
    lines = [ln for ln in bad.output.splitlines() if ln.strip()]
    assert lines == ["error: episodes: index 9 is out of range [0, 4) (the dataset has 4 episodes)"]
    assert not (tmp_path / "x.rrd").exists()
    word = runner.invoke(
        app, ["viz", "dataset", str(dataset), "--episodes", "a", "--out", str(tmp_path / "x.rrd")]
    )
    assert word.exit_code == 2 and "episodes: 'a' is not a list of indices" in word.output
    none = runner.invoke(app, ["viz", "dataset", str(tmp_path / "nope"), "--out", str(tmp_path / "x.rrd")])
    assert none.exit_code == 2 and "nope" in none.output

    monkeypatch.setitem(sys.modules, "rerun", None)  # rerun-sdk not installed
    missing = runner.invoke(app, ["viz", "dataset", str(dataset), "--out", str(tmp_path / "x.rrd")])
    assert missing.exit_code == 1 and "pip install 'rerun-sdk==0.47.0'" in missing.output
    monkeypatch.delitem(sys.modules, "rerun")

    pytest.importorskip("rerun")
    ok = runner.invoke(
        app, ["viz", "dataset", str(dataset), "--max-episodes", "2", "--out", str(tmp_path / "b" / "ok.rrd")]
    )
    assert ok.exit_code == 0, ok.output
    assert "2 episodes" in ok.output and (tmp_path / "b" / "ok.rrd").stat().st_size > 1000
