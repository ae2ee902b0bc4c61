"""Clouds as dense as the model's training clouds (perception/density.py) and what plan makes of them."""

import json
from pathlib import Path

import numpy as np
import pytest

from sponge.cli import main
from sponge.data import dataset_file
from sponge.geometry.dishes import make_dish, square_dish
from sponge.geometry.mesh_io import write_obj
from sponge.model.nets import load_model
from sponge.model.train import cloud_spacing
from sponge.perception.camera import capture, look
from sponge.perception.density import at_density, spacing

DATA = Path(__file__).resolve().parents[1] / "data" / "contact_v5.h5"
TRAY = dict(half_x=0.21, half_y=0.15, depth=0.04, corner_radius=0.04)  # 42 x 30 cm: larger than any training dish


@pytest.fixture(scope="module")
def bundled():
    return load_model("default")


def test_the_bundled_card_records_its_training_clouds_spacing(bundled):
    if not DATA.is_file():
        pytest.skip(f"{DATA} is not available")
    recorded = bundled.card["cloud_spacing_m"]
    assert recorded == pytest.approx(cloud_spacing(dataset_file.load(DATA)), rel=1e-12)
    assert bundled.spacing_range == (recorded["min"], recorded["max"])
    assert 0.002 < recorded["min"] < recorded["median"] < recorded["max"] < 0.008


def test_clouds_in_range_are_kept_and_others_made_denser_or_sparser(bundled):
    low, high = bundled.spacing_range
    calls = []

    def bowl_cloud(n):
        calls.append(n)
        return capture(make_dish("bowl"), n)

    # The built-in bowl at 2048 points lies inside the range: the very cloud asked for, made once.
    kept = at_density(bowl_cloud, 2048, bundled.spacing_range)
    assert calls == [2048] and low <= spacing(kept) <= high
    assert np.array_equal(kept.points, capture(make_dish("bowl"), 2048).points)
    # 8192 points on it would lie closer than any training cloud: thinned to the densest one.
    thinned = at_density(bowl_cloud, 8192, bundled.spacing_range)
    assert len(thinned) < 8192 and spacing(thinned) == pytest.approx(low, rel=0.01) and spacing(thinned) >= low
    # A 42 x 30 cm tray at 2048 points is sparser than any: more points, to the sparsest training cloud.
    tray = look(square_dish(**TRAY))  # one look, thinned to each count
    sparse = tray.cloud(2048)
    assert spacing(sparse) > 1.3 * high
    fitted = at_density(tray.cloud, 2048, bundled.spacing_range)
    assert len(fitted) > 2048 and spacing(fitted) <= high and spacing(fitted) == pytest.approx(high, rel=0.01)
    # A model that takes any density (the rigid footprint, the physics) gets the cloud as asked.
    assert len(at_density(tray.cloud, 2048, None)) == 2048


def test_the_camera_rises_to_see_a_dish_wider_than_its_view_along_either_side():
    # The image is 640 x 480 pixels, its 45 degree field of view along the 480: at 0.5 m above the dish
    # it sees 0.21 m either side along y and 0.28 m along x. The check once read both against x.
    wide = capture(square_dish(half_x=0.25, half_y=0.1), 1024)
    assert wide.camera_position[2] == pytest.approx(0.5 + 0.045)  # fits: as asked (the dish is 4.5 cm tall)
    for half_x, half_y in ((0.1, 0.25), (0.45, 0.3)):  # too long along y; a 90 x 60 cm sink-sized tray
        dish = square_dish(half_x=half_x, half_y=half_y)
        cloud = capture(dish, 1024)
        above = cloud.camera_position[2] - dish.mesh.bounds[1, 2]
        assert above > 0.5 and max(half_x / np.tan(np.radians(22.5)) / 1.33, half_y / np.tan(np.radians(22.5))) < above
        # Seen whole: the cloud reaches the rim on all four sides.
        lo, hi = dish.mesh.bounds
        assert np.allclose(cloud.points[:, :2].min(axis=0), lo[:2], atol=0.01)
        assert np.allclose(cloud.points[:, :2].max(axis=0), hi[:2], atol=0.01)


def test_plan_gives_a_large_dish_more_points_and_flags_a_cloud_too_sparse(tmp_path, capsys, bundled):
    low, high = bundled.spacing_range
    mesh = write_obj(square_dish(**TRAY).mesh, tmp_path / "tray.obj")
    out = tmp_path / "plan"
    assert main(["plan", "--dish", str(mesh), "--centres", "24", "--target", "0.3", "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["cloud_points"] > 2048 and summary["point_spacing_m"] <= high + 1e-6  # rounded to 1 um
    assert "note: planning on" in captured.err and len(captured.err.strip().splitlines()) == 1
    record = json.loads((out / "plan.json").read_text())
    assert len(record["cloud"]["points"]) == summary["cloud_points"]
    # A cloud with too few points to be made denser (8 mm apart): planned as it is, with a one-line warning.
    xy = np.stack(np.meshgrid(np.linspace(-0.2, 0.2, 50), np.linspace(-0.15, 0.15, 38)), -1).reshape(-1, 2)
    flat = tmp_path / "flat.xyz"
    np.savetxt(flat, np.c_[xy, np.zeros(len(xy))])
    assert main(["plan", "--cloud", str(flat), "--segmented", "--centres", "16", "--target", "0.3",
                 "--out", str(tmp_path / "flat"), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["cloud_points"] == len(xy) and summary["point_spacing_m"] > 1.05 * high
    assert "warning: the cloud's points lie" in captured.err
