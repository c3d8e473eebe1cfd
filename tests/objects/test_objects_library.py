"""Library build, determinism, splits, watertightness, artifact I/O and verification, stage, CLI."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pydantic
import pytest
import trimesh
from typer.testing import CliRunner

from padhoi.objects import asset_from_mesh, build_library, load_library, make_bps_basis, write_library
from padhoi.objects.cli import app
from padhoi.objects.library import omomo_largebox_path
from padhoi.objects.stage import OBJECTS_STAGE, run_objects_stage
from padhoi.stage import StageContext


@pytest.fixture(scope="module")
def built(tmp_path_factory, make_config):
    config = make_config()
    library = build_library(config)
    out = tmp_path_factory.mktemp("objects")
    write_library(library, out)
    return config, library, out


def test_counts_watertight_and_object_frame(built):
    config, library, _ = built
    assert len(library) == 3 + 2 + 3 + 2
    for asset in library:
        assert asset.watertight and asset.mesh.is_watertight and asset.mesh.is_volume
        assert np.allclose(asset.mesh.bounds.sum(axis=0), 0.0, atol=1e-9)  # origin = AABB centre
        assert np.isclose(asset.resting_height, -asset.mesh.bounds[0, 2])
        assert np.isclose(asset.volume_m3, asset.mesh.volume)
        assert asset.mass_kg == pytest.approx(asset.volume_m3 * asset.params["density_kg_m3"])
        assert asset.bps.shape == (64, 3)
    for box in library.select(family="box"):
        assert np.all((box.extents >= 0.3) & (box.extents <= 0.4))
    for chair in library.select(family="chair"):
        top = chair.extents[2]
        assert top == pytest.approx(chair.params["seat_height_m"] + chair.params["back_height_m"])
        assert len(chair.primitives) == (10 if chair.params["has_armrests"] else 6)


def test_seeded_determinism_and_stable_prefix(make_config):
    a = build_library(make_config())
    b = build_library(make_config())
    assert a.ids == b.ids
    for x, y in zip(a, b, strict=False):
        assert x.params == y.params and x.primitives == y.primitives and np.array_equal(x.bps, y.bps)
    grown = build_library(make_config(chairs={"count": 5, "armrest_probability": 0.5}))
    assert grown["chair_002"].params == a["chair_002"].params
    other = build_library(make_config(seed=8))
    assert other["table_000"].params != a["table_000"].params


def test_unseen_assignment(make_config):
    config = make_config(
        unseen={
            "families": ["platform"],
            "ranges": [{"family": "box", "param": "size_x_m", "low": 0.35, "high": 0.4}],
        }
    )
    library = build_library(config)
    for asset in library:
        expected = asset.family == "platform" or (asset.family == "box" and asset.params["size_x_m"] >= 0.35)
        assert (asset.split == "unseen") == expected, asset.object_id
    assert {a.split for a in library} == {"seen", "unseen"}
    arms = build_library(
        make_config(unseen={"ranges": [{"family": "chair", "param": "has_armrests", "low": 1, "high": 1}]})
    )
    chairs = arms.select(family="chair")
    assert {c.split for c in chairs} == {"seen", "unseen"}
    assert all((c.split == "unseen") == c.params["has_armrests"] for c in chairs)
    all_seen = build_library(make_config(unseen={"families": [], "ranges": []}))
    assert {a.split for a in all_seen} == {"seen"}


@pytest.mark.parametrize(
    "overrides,field",
    [
        ({"boxes": {"edge_m": [0.4, 0.3]}}, "objects.boxes.edge_m"),
        ({"tables": {"height_m": [-0.1, 0.5]}}, "objects.tables.height_m"),
        ({"chairs": {"armrest_height_m": [0.2, 0.4]}}, "objects.chairs.armrest_height_m"),
        (
            {"unseen": {"ranges": [{"family": "chair", "param": "colour", "low": 0, "high": 1}]}},
            "objects.unseen.ranges.param",
        ),
        (
            {"unseen": {"ranges": [{"family": "chair", "param": "seat_height_m", "low": 0.9, "high": 1.0}]}},
            "objects.unseen.ranges",
        ),
        ({"real_meshes": [{"path": "a.obj", "object_id": "x", "family": "box"}] * 2}, "objects.real_meshes"),
        ({"bps_pionts": 10}, "bps_pionts"),
    ],
)
def test_bad_config_names_the_field(overrides, field, make_config):
    with pytest.raises(pydantic.ValidationError, match=field.replace(".", r"\.")):
        make_config(**overrides)


def test_artifact_roundtrip(built):
    _, library, out = built
    loaded = load_library(out)
    assert loaded.ids == library.ids
    assert np.array_equal(loaded.bps_basis, library.bps_basis)
    assert np.load(out / "bps.npy").shape == (len(library), 64, 3)
    catalog = json.loads((out / "catalog.json").read_text())
    assert catalog[0]["primitives"][0]["type"] == "box" and len(catalog[0]["primitives"][0]["quat"]) == 4
    points = np.random.default_rng(0).uniform(-0.5, 0.5, size=(50, 3))
    for oid in ("table_000", "chair_001"):
        assert np.allclose(loaded[oid].sdf(points), library[oid].sdf(points))
        assert loaded[oid].mesh.is_watertight


def _copy(out: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(out, dst)
    return dst


def test_verification_catches_disagreements(built, tmp_path):
    _, _, out = built
    broken = _copy(out, tmp_path)
    (broken / "meshes" / "box_001.obj").unlink()
    with pytest.raises(ValueError, match="box_001"):
        load_library(broken)
    shutil.rmtree(broken)

    broken = _copy(out, tmp_path)
    catalog = json.loads((broken / "catalog.json").read_text())
    catalog[2]["extents"][0] += 0.05
    (broken / "catalog.json").write_text(json.dumps(catalog))
    with pytest.raises(ValueError, match="extents"):
        load_library(broken)
    shutil.rmtree(broken)

    broken = _copy(out, tmp_path)
    np.save(broken / "bps.npy", np.zeros((2, 64, 3), np.float32))
    with pytest.raises(ValueError, match="bps.npy"):
        load_library(broken)
    shutil.rmtree(broken)

    broken = _copy(out, tmp_path)
    shutil.copy(broken / "meshes" / "box_000.obj", broken / "meshes" / "stray.obj")
    with pytest.raises(ValueError, match="stray.obj"):
        load_library(broken)


def test_real_mesh_import_and_units(tmp_path):
    mesh = trimesh.creation.annulus(r_min=0.1, r_max=0.2, height=0.3)
    mesh.apply_translation([1.0, 2.0, 0.15])
    path = tmp_path / "ring.ply"
    mesh.export(path)
    basis = make_bps_basis(32, 1.0, 0)
    asset = asset_from_mesh(path, basis, family="ring", split="unseen", grid_resolution=24, bps_samples=2000)
    assert asset.sdf_kind == "grid" and asset.split == "unseen"
    assert np.allclose(asset.params["source_offset_m"], [1.0, 2.0, 0.15], atol=1e-6)
    assert np.allclose(asset.mesh.bounds.sum(axis=0), 0.0, atol=1e-9)
    assert asset.volume_m3 == pytest.approx(mesh.volume, rel=1e-6)
    # hole of the ring is outside, the wall inside
    phi = asset.sdf(np.array([[0.0, 0.0, 0.0], [0.15, 0.0, 0.0]]))
    assert phi[0] > 0.05 and phi[1] < -0.02
    mm = tmp_path / "ring_mm.ply"
    mesh.copy().apply_scale(1000.0).export(mm)
    with pytest.raises(ValueError, match="scale = 0.001"):
        asset_from_mesh(mm, basis)
    assert asset_from_mesh(
        mm, basis, scale=0.001, grid_resolution=12, bps_samples=500
    ).extents == pytest.approx(mesh.extents, rel=1e-6)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        asset_from_mesh(tmp_path / "nope.obj", basis)


def test_stage_writes_loadable_artifact_with_omomo_largebox(tmp_path, make_config):
    pytest.importorskip("holosoma_retargeting")
    config = make_config(
        include_omomo_largebox=True,
        boxes={"count": 1},
        tables={"count": 1},
        chairs={"count": 1},
        platforms={"count": 1},
    )
    seen = []
    ctx = StageContext(config=config, inputs={}, out_dir=tmp_path, progress=lambda f, m: seen.append(f))
    figures = run_objects_stage(ctx)
    json.dumps(figures)
    assert figures["objects"] == 5 and figures["grid_sdf"] == 1
    assert figures["per_family"]["box"] == 2 and seen[-1] == 1.0
    library = load_library(tmp_path)
    box = library["omomo_largebox"]
    assert box.sdf_kind == "grid" and box.family == "box"
    assert np.all((box.extents > 0.3) & (box.extents < 0.5))  # metres
    assert box.sdf(np.zeros(3)) < -0.1 and box.sdf(np.array([0.0, 0.0, 0.4])) > 0.1
    assert (
        OBJECTS_STAGE.name == "objects"
        and OBJECTS_STAGE.config_section == "objects"
        and OBJECTS_STAGE.upstream == ()
    )
    assert omomo_largebox_path().name == "largebox.obj"


def test_cli_build_show_bps(tmp_path):
    cfg = tmp_path / "objects.toml"
    cfg.write_text(
        "[objects]\ninclude_omomo_largebox = false\nbps_points = 32\nbps_surface_samples = 1000\n"
        "[objects.boxes]\ncount = 2\n[objects.tables]\ncount = 1\n[objects.chairs]\ncount = 1\n[objects.platforms]\ncount = 0\n"
    )
    runner = CliRunner()
    result = runner.invoke(app, ["build", str(tmp_path / "lib"), "--config", str(cfg)])
    assert result.exit_code == 0, result.output
    assert len(load_library(tmp_path / "lib")) == 4
    result = runner.invoke(app, ["show", str(tmp_path / "lib")])
    assert result.exit_code == 0 and "table_000" in result.output
    mesh_path = tmp_path / "lib" / "meshes" / "chair_000.obj"
    result = runner.invoke(
        app, ["bps", str(mesh_path), "--library", str(tmp_path / "lib"), "--out", str(tmp_path / "f.npy")]
    )
    assert result.exit_code == 0, result.output
    assert np.load(tmp_path / "f.npy").shape == (32, 3)
