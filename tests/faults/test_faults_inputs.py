"""Implausible user inputs are one clear error naming the input: open or flat meshes, non-finite waypoints."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import typer

from padhoi.diffusion.cli import parse_waypoints
from padhoi.objects.library import load_mesh


def _save(mesh: trimesh.Trimesh, path) -> str:
    mesh.export(path)
    return str(path)


def test_an_open_mesh_is_refused_and_a_fillable_hole_is_repaired(tmp_path):
    box = trimesh.creation.box((0.3, 0.3, 0.3))
    holed = trimesh.Trimesh(box.vertices, box.faces[:-1], process=False)  # one triangle missing: fillable
    with pytest.warns(UserWarning, match="holes were filled"):
        mesh = load_mesh(_save(holed, tmp_path / "holed.ply"), field_name="MESH")
    assert mesh.is_watertight
    can = trimesh.creation.cylinder(radius=0.15, height=0.3, sections=24)
    side = np.abs(can.face_normals[:, 2]) < 0.5
    tube = trimesh.Trimesh(can.vertices, can.faces[side], process=False)  # no caps: two 24-edge holes
    with pytest.raises(ValueError, match=r"MESH: .*tube\.ply is an open surface \(48 boundary edges"):
        load_mesh(_save(tube, tmp_path / "tube.ply"), field_name="MESH")


def test_a_flat_mesh_names_its_file(tmp_path):
    tri = trimesh.Trimesh([[0, 0, 0], [0.3, 0, 0], [0, 0.3, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(ValueError, match=r"MESH: .*tri\.ply"):
        load_mesh(_save(tri, tmp_path / "tri.ply"), field_name="MESH")


def test_waypoints_must_be_finite_and_bounded():
    with pytest.raises(typer.BadParameter, match="finite number"):
        parse_waypoints("nan,0;inf,1")
    with pytest.raises(typer.BadParameter, match="finite number"):
        parse_waypoints("0,0;1e30,1")
    np.testing.assert_allclose(parse_waypoints("0,0;1.5,-2"), [[0, 0], [1.5, -2]])
