import numpy as np
import pytest
import trimesh
from conftest import ycb

from sponge.exceptions import InputError
from sponge.geometry.mesh_io import load_dish, resolve_dish, up_axis_rotation


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_up_axis_rotation_is_proper_and_maps_up_to_z(axis):
    rotation = up_axis_rotation(axis)
    assert np.allclose(rotation @ rotation.T, np.eye(3))
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    up = {"x": [1, 0, 0], "y": [0, 1, 0], "z": [0, 0, 1]}[axis]
    assert np.allclose(rotation @ up, [0, 0, 1])


def test_ycb_bowl_loads_y_up_and_keeps_its_coordinates():
    path = ycb("bowl")
    raw = trimesh.load(path, force="mesh")
    dish = load_dish(path, up_axis="y")
    # Y-up -> Z-up: the raw y range becomes the z range, nothing recentred or scaled.
    assert dish.mesh.bounds[:, 2] == pytest.approx(raw.bounds[:, 1], abs=1e-9)
    assert dish.mesh.bounds[:, 0] == pytest.approx(raw.bounds[:, 0], abs=1e-9)
    assert dish.convex_parts is None and dish.source["up_axis"] == "y"
    assert len(dish.source["sha256"]) == 64


def test_non_watertight_plate_loads():
    dish = load_dish(ycb("plate"), up_axis="y")
    assert not dish.mesh.is_watertight
    assert 0.25 < dish.mesh.extents[0] < 0.27


def test_millimetre_mesh_is_refused(tmp_path):
    mesh = trimesh.creation.box(extents=[150.0, 150.0, 50.0])
    path = tmp_path / "bowl_mm.stl"
    mesh.export(path)
    with pytest.raises(InputError, match="millimetres"):
        load_dish(path)


def test_empty_and_missing_files_are_refused(tmp_path):
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing here\n")
    with pytest.raises(InputError):
        load_dish(empty)
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"\x00\x01 not a ply")
    with pytest.raises(InputError):
        load_dish(garbage)
    with pytest.raises(InputError, match="does not exist"):
        load_dish(tmp_path / "missing.obj")
    with pytest.raises(InputError, match="unknown dish"):
        resolve_dish("teapot")
    with pytest.raises(InputError, match="up-axis"):
        load_dish(empty, up_axis="w")
