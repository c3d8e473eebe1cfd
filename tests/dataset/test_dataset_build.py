"""Records → dataset folder → loader windows; the shards stage; the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from padhoi.dataset import features as F
from padhoi.dataset.build import EPISODE_COLUMNS, build_dataset
from padhoi.dataset.cli import app
from padhoi.dataset.configuration_dataset import MixConfig, ShardsConfig, SplitConfig
from padhoi.dataset.loader import HOIWindowDataset, make_loader
from padhoi.dataset.store import HOIDataStore
from storage.episodic import MissingShardError

CFG = ShardsConfig(chunk_frames=64, shard_frames=256, split=SplitConfig(seed=1, val_fraction=0.15))


def _split_sources(records):
    return [
        ("motions", "kmot", [r for r in records if r.source == "real"]),
        ("refine", "kref", [r for r in records if r.source == "sim"]),
    ]


@pytest.fixture
def dataset_dir(tmp_path, records, objects_dir) -> Path:
    out = tmp_path / "ds"
    build_dataset(_split_sources(records), objects_dir, out, CFG, sdf=None)
    return out


def test_build_manifest_and_verify(tmp_path, records, objects_dir) -> None:
    out = tmp_path / "ds"
    fig = build_dataset(_split_sources(records), objects_dir, out, CFG, sdf=None)
    assert fig["skipped_no_rotations"] == 1 and fig["skipped_no_object"] == 1
    assert fig["episodes_real"] == 5 and fig["episodes_sim"] == 8
    ds = HOIDataStore(out)
    assert ds.verify() == {
        "episodes": 13,
        "frames": fig["frames"],
        "shards": int(np.ceil(fig["frames"] / 256)),
    }
    df = ds.episodes_frame()
    assert tuple(df.columns) == EPISODE_COLUMNS
    assert set(df.loc[df.object_id == "table_u", "split"]) == {"test_unseen"}
    assert not set(df.loc[df.split.isin(["train", "val"]), "object_id"]) & {"table_u"}
    assert df.loc[df.source == "sim", "success"].all() and df.loc[df.source == "real", "success"].isna().all()
    assert (df.upstream_key == np.where(df.source == "real", "kmot", "kref")).all()
    assert [ds.texts[i] for i in df.text_id] == df.text.tolist()
    # stored arrays are the records' data
    rec = records[0]
    ep = ds.reader.read_episode(0)
    np.testing.assert_allclose(ep["joints"], rec.joints, atol=1e-6)
    np.testing.assert_array_equal(ep["contacts"][:, :2].astype(bool), rec.contacts)
    mean, std = ds.stats
    assert mean.shape == (220,) and np.all(std >= CFG.std_floor) and fig["stats_frames"] > 0


def test_corrupt_dataset_is_reported(dataset_dir) -> None:
    (dataset_dir / "store.zarr" / "data" / "joints" / "c" / "1" / "0" / "0").unlink()
    with pytest.raises(MissingShardError, match="'joints' shard 1"):
        HOIDataStore(dataset_dir).verify(checksums=False)
    res = CliRunner().invoke(app, ["verify", "--store", str(dataset_dir)])
    assert res.exit_code == 2 and "missing" in res.output


def test_loader_windows_and_ragged_edges(dataset_dir) -> None:
    ds = HOIWindowDataset(dataset_dir, "all", window=120, stride=50)
    store = HOIDataStore(dataset_dir)
    lengths = store.episodes.column("length").to_pylist()
    # every episode: windows every 50 frames + one ending at its last frame; short ones padded
    for e, n in enumerate(lengths):
        starts = ds.index[ds.index[:, 0] == e, 1].tolist()
        assert starts[0] == 0 and (starts[-1] + 120 == n if n > 120 else starts == [0])
    short = int(np.flatnonzero(ds.index[:, 0] == lengths.index(45))[0])
    item = ds[short]
    assert item["length"] == 45 and item["valid"].sum() == 45
    m = item["motion"].numpy()
    assert np.array_equal(m[45:], np.repeat(m[44:45], 75, 0))  # padding repeats the last frame
    assert (
        item["cond_mask"].shape == (120, 220)
        and item["cond_mask"][44, :3].all()
        and not item["cond_mask"][59].any()
    )
    # canonical window maps back to the stored world frames
    last = int(np.flatnonzero(ds.index[:, 0] == 0)[-1])
    it = ds[last]
    world = store.episode_features(0)[it["start"] : it["start"] + 120]
    np.testing.assert_allclose(
        F.decanonicalize(it["motion"].numpy().astype(np.float64), it["canon"].numpy().astype(np.float64)),
        world,
        atol=2e-5,
    )
    assert it["start"] + 120 == lengths[0]
    parts = F.features_to_sequence(it["motion"].numpy())
    np.testing.assert_allclose(parts["joints"][0, 0, :2], 0.0, atol=1e-5)
    assert it["bps"].shape == (1024, 3) and it["object_id"] == "omomo_largebox"
    batch = next(iter(make_loader(HOIWindowDataset(dataset_dir, "train"), batch_size=4)))
    assert batch["motion"].shape == (4, 120, 220) and batch["motion"].dtype == torch.float32
    assert len(batch["text"]) == 4 and batch["canon"].shape == (4, 3)


def test_loader_normalize_and_split_filter(dataset_dir) -> None:
    raw = HOIWindowDataset(dataset_dir, "train", with_contacts=False)
    norm = HOIWindowDataset(dataset_dir, "train", with_contacts=False, normalize=True)
    assert raw[0]["motion"].shape == (120, 216)
    np.testing.assert_allclose(
        norm.denormalize(norm[0]["motion"]).numpy(), raw[0]["motion"].numpy(), atol=1e-4
    )
    store = HOIDataStore(dataset_dir)
    test_eps = set(HOIWindowDataset(dataset_dir, "test_unseen").episodes)
    assert test_eps == set(store.splits["test_unseen"]) and not test_eps & set(raw.episodes)
    with pytest.raises(ValueError, match="split="):
        HOIWindowDataset(dataset_dir, "training")


def test_substitute_mix_in_build(tmp_path, records, objects_dir) -> None:
    cfg = CFG.model_copy(
        update={
            "split": SplitConfig(
                seed=0, val_fraction=0.0, mix=MixConfig(mode="substitute", sim_fraction=0.5, budget=4)
            )
        }
    )
    fig = build_dataset(_split_sources(records), objects_dir, tmp_path / "m", cfg, sdf=None)
    assert fig["train_episodes"] == 4 and fig["train_sim"] == 2
    df = HOIDataStore(tmp_path / "m").episodes_frame()
    assert (df.split == "unused").sum() == fig["unused_episodes"] > 0


def test_stage_with_zero_sim_episodes(tmp_path, library_dir, monkeypatch) -> None:
    """Real objects library (SDF → penetration), real MotionRecords, an empty refine artifact."""
    from dataset_fixtures import make_record, run_shards_stage

    from padhoi.motion.record import write_records

    rng = np.random.default_rng(7)
    fakes = [
        make_record(rng, f"clip{i}", 80 + 30 * i, o)
        for i, o in enumerate(["box_000", "box_001", "chair_000", "table_000"])
    ]
    write_records(tmp_path / "motions" / "records", fakes)  # the motions artifact layout
    (tmp_path / "refine").mkdir()
    out = tmp_path / "out"
    fig = run_shards_stage(
        out,
        {"motions": tmp_path / "motions", "refine": tmp_path / "refine", "objects": library_dir},
        {"motions": "a", "refine": "b", "objects": "c"},
    )
    json.dumps(fig)  # manifest-ready
    assert fig["episodes_sim"] == 0 and fig["episodes_real"] == 4 and fig["records_refine"] == 0
    assert fig["test_unseen_episodes"] == 1 and fig["mean_penetration_m"] is not None
    assert sorted(p.name for p in out.iterdir()) == [
        "episodes.parquet",
        "objects.npz",
        "splits.json",
        "stats.npz",
        "store.zarr",
        "texts.json",
    ]
    ds = HOIDataStore(out)
    ds.verify()
    assert ds.episodes_frame().object_family.tolist() == ["box", "box", "chair", "table"]


def test_fk_used_when_joints_missing(tmp_path, records, objects_dir) -> None:
    rec = records[1]
    rec.joints = None
    calls = []

    def fk(r):
        calls.append(r.name)
        return np.zeros((len(r.root_trans), 24, 3))

    fig = build_dataset([("motions", "k", [rec])], objects_dir, tmp_path / "f", CFG, fk=fk, sdf=None)
    assert calls == ["real_short"] and fig["fk_computed"] == 1


def test_contacts_from_sdf_when_unlabelled(tmp_path, records, objects_dir) -> None:
    rec = records[1]
    rec.contacts = None

    def sdf(obj, pts):  # sphere of radius 0.5 m
        return np.linalg.norm(pts, axis=-1) - 0.5

    fig = build_dataset([("motions", "k", [rec])], objects_dir, tmp_path / "c", CFG, sdf=sdf)
    ds = HOIDataStore(tmp_path / "c")
    c = ds.reader.read_episode(0)["contacts"][:, :2].astype(bool)
    hands = rec.joints[:, 22:24] - rec.obj_trans[:, None]
    np.testing.assert_array_equal(c, np.linalg.norm(hands, axis=-1) - 0.5 < 0.05)
    assert fig["contacts_from_sdf"] == 1 and fig["mean_penetration_m"] is not None


def test_cli_info_ls_show(dataset_dir, tmp_path) -> None:
    runner = CliRunner()
    png = tmp_path / "hist.png"
    res = runner.invoke(app, ["info", "--store", str(dataset_dir), "--plot", str(png)])
    assert res.exit_code == 0, res.output
    assert "13 / " in res.output and png.stat().st_size > 1000
    res = runner.invoke(app, ["ls", "--store", str(dataset_dir), "--source", "sim"])
    assert res.exit_code == 0 and "8 episodes" in res.output
    res = runner.invoke(
        app, ["show", "real:real_chair", "--store", str(dataset_dir), "--plot", str(tmp_path / "e.png")]
    )
    assert res.exit_code == 0 and "chair_a" in res.output and (tmp_path / "e.png").exists()
    res = runner.invoke(app, ["show", "nope", "--store", str(dataset_dir)])
    assert res.exit_code == 1 and "no episode" in res.output
    res = runner.invoke(app, ["info", "--store", str(tmp_path / "missing")])
    flat = " ".join(res.output.replace("│", " ").split())  # rich boxes and wraps the message
    assert res.exit_code == 2 and "does not exist" in flat  # a usage error naming what to give


@pytest.mark.slow
def test_loader_spawn_worker(dataset_dir) -> None:
    ds = HOIWindowDataset(dataset_dir, "train")
    loader = torch.utils.data.DataLoader(ds, batch_size=3, num_workers=1, multiprocessing_context="spawn")
    batches = list(loader)
    assert sum(len(b["motion"]) for b in batches) == len(ds)
    torch.testing.assert_close(batches[0]["motion"][0], ds[0]["motion"])


@pytest.mark.slow
def test_parallel_shard_writers_in_build(tmp_path, records, objects_dir) -> None:
    cfg = CFG.model_copy(update={"writers": 2, "chunk_frames": 32, "shard_frames": 128})
    build_dataset(_split_sources(records), objects_dir, tmp_path / "p", cfg, sdf=None)
    serial = tmp_path / "s"
    build_dataset(
        _split_sources(records), objects_dir, serial, cfg.model_copy(update={"writers": 1}), sdf=None
    )
    a, b = HOIDataStore(tmp_path / "p"), HOIDataStore(serial)
    a.verify()
    np.testing.assert_array_equal(a.reader.read_array("joints"), b.reader.read_array("joints"))


def test_coarse_only_shards_take_the_sim_episodes_from_retarget(tmp_path, library_dir) -> None:
    """``shards.sim_stage = "retarget"`` (Table 3's Coarse-only row) reads the retarget artifact, not refine."""
    from dataset_fixtures import make_record, run_shards_stage

    from padhoi.motion.record import write_records

    rng = np.random.default_rng(3)

    def records(prefix: str, n: int, source: str) -> list:
        return [make_record(rng, f"{prefix}{i}", 90, "box_000", source=source) for i in range(n)]

    write_records(tmp_path / "motions" / "records", records("clip", 2, "real"))
    write_records(tmp_path / "retarget" / "records", records("coarse", 3, "sim"))
    write_records(tmp_path / "refine" / "records", records("refined", 1, "sim"))
    inputs = {k: tmp_path / k for k in ("motions", "retarget", "refine")} | {"objects": library_dir}
    figures = {}
    for stage in ("refine", "retarget"):
        out = tmp_path / f"out_{stage}"
        keys = {"motions": "a", "retarget": "b", "refine": "c", "objects": "d"}
        figures[stage] = run_shards_stage(out, inputs, keys, sim_stage=stage)
        assert set(HOIDataStore(out).episodes_frame().upstream_stage) == {"motions", stage}
    assert figures["refine"]["episodes_sim"] == 1 and figures["retarget"]["episodes_sim"] == 3
    assert figures["retarget"]["episodes_real"] == figures["refine"]["episodes_real"] == 2
