
import numpy as np
import pytest
import trimesh

from sponge.cli import main
from sponge.geometry.dishes import make_dish
from sponge.perception.scan import ScanSpec, segment_scan, table_plane
from sponge.perception.synthetic import render_scan
from sponge.plan.plan_file import read_plan


@pytest.fixture(scope="module")
def bowl_scan():
    dish = make_dish("bowl")
    points, pose = render_scan(dish, eye=(0.15, -0.3, 0.5), noise=0.001, outliers=0.02, seed=1)
    return dish, points, pose


def test_segmented_scan_is_the_dish_standing_on_the_table(bowl_scan):
    dish, points, pose = bowl_scan
    seg = segment_scan(points)
    cloud = seg.view.cloud(2048)
    assert len(cloud) == 2048
    # Back to the world: the kept points lie on the bowl (2 % outliers and 1 mm noise were added).
    table_to_scan = np.linalg.inv(seg.scan_to_table)
    world = (cloud.points @ table_to_scan[:3, :3].T + table_to_scan[:3, 3]) @ pose[:3, :3].T + pose[:3, 3]
    distance = np.abs(trimesh.proximity.ProximityQuery(dish.mesh).signed_distance(world))
    assert np.percentile(distance, 95) < 0.003
    # The table frame stands on the table, Z up: heights from the rim down to the foot of the bowl.
    assert cloud.points[:, 2].min() > -0.003 and np.percentile(cloud.points[:, 2], 99.5) == pytest.approx(0.054, abs=0.004)
    assert np.linalg.norm(cloud.points[:, :2].mean(axis=0)) < 0.03
    assert np.all(np.sum(cloud.normals * (cloud.camera_position - cloud.points), axis=1) > 0)  # toward the camera
    assert seg.counts["table"] > seg.counts["dish"] > 1000


def _distances_to_the_dish(dish, pose, seg):
    table_to_scan = np.linalg.inv(seg.scan_to_table)
    world = (seg.view.points @ table_to_scan[:3, :3].T + table_to_scan[:3, 3]) @ pose[:3, :3].T + pose[:3, 3]
    return np.abs(trimesh.proximity.ProximityQuery(dish.mesh).signed_distance(world))


def test_smoothing_takes_the_sensor_noise_off_the_dish_and_the_table_measures_it(bowl_scan):
    dish, points, pose = bowl_scan
    smoothed, raw = segment_scan(points), segment_scan(points, spec=ScanSpec(smoothing_neighbours=0))
    near, far = _distances_to_the_dish(dish, pose, smoothed), _distances_to_the_dish(dish, pose, raw)
    assert np.median(near) < 0.6 * np.median(far) and np.percentile(near, 95) < 0.7 * np.percentile(far, 95)
    # 1 mm along the rays, tilted and partly averaged by the 2 mm grid: ~0.76 mm across the table.
    assert 0.0005 < smoothed.table_spread < 0.001
    clean, _ = render_scan(dish, eye=(0.15, -0.3, 0.5), noise=0.0, outliers=0.02, seed=1)
    assert segment_scan(clean).table_spread < 0.00005


def test_the_table_plane_is_found_under_clutter_and_again_for_the_same_seed():
    rng = np.random.default_rng(3)
    truth = np.array([0.1, -0.05, -1.0]) / np.linalg.norm([0.1, -0.05, -1.0])  # z = 0.1 x - 0.05 y + 0.5
    xy = rng.uniform(-0.3, 0.3, (20000, 2))
    table = np.column_stack([xy, 0.1 * xy[:, 0] - 0.05 * xy[:, 1] + 0.5 + rng.normal(0, 0.001, len(xy))])
    box = table[:5000] + truth * -rng.uniform(0.01, 0.1, (5000, 1))  # stands on the table, off its plane
    points = np.vstack([table, box, rng.uniform(table.min(axis=0), table.max(axis=0), (1000, 3))])
    normal, offset, inliers = table_plane(points, 0.004, seed=0)
    normal, offset = (normal, offset) if normal @ truth > 0 else (-normal, -offset)
    assert np.degrees(np.arccos(min(1.0, normal @ truth))) < 0.1
    assert abs(offset - (-0.5 * truth[2])) < 0.0002
    assert np.isin(np.arange(20000), inliers).mean() > 0.99  # nearly all the table (noise 1 mm, band 4 mm)
    assert np.isin(np.arange(20000, 25000), inliers).mean() < 0.05  # and little of the box
    again = table_plane(points, 0.004, seed=0)
    assert np.array_equal(again[2], inliers) and np.array_equal(np.abs(again[0]), np.abs(normal))


@pytest.mark.parametrize("name, eye", [("bowl", (0.15, -0.3, 0.5)), ("bowl", (0.4, -0.25, 0.25)),
                                       ("plate", (0.15, -0.3, 0.5))])
def test_the_dish_floor_the_table_took_is_added_back(name, eye):
    # The built-in dishes' floors lie 4 mm above the table, under the 5 mm that counts as table. From
    # the low view the table is also seen under the bowl's rim, inside its outline: that stays table.
    dish = make_dish(name)
    points, pose = render_scan(dish, eye=eye, noise=0.001, outliers=0.02, seed=1)
    seg = segment_scan(points)
    low = seg.view.points[seg.view.points[:, 2] < ScanSpec().min_height]
    assert len(low) >= seg.counts["floor"] > (50 if eye[2] < 0.3 else 500)
    table_to_scan = np.linalg.inv(seg.scan_to_table)
    world = (low @ table_to_scan[:3, :3].T + table_to_scan[:3, 3]) @ pose[:3, :3].T + pose[:3, 3]
    assert np.abs(trimesh.proximity.ProximityQuery(dish.mesh).signed_distance(world)).max() < 0.003
    assert np.hypot(world[:, 0], world[:, 1]).max() < (0.055 if name == "bowl" else 0.08)  # inside the foot
    without = segment_scan(points, spec=ScanSpec(floor_eps=1e-6))  # every point its own piece: none kept
    assert without.counts["floor"] == 0 and without.counts["dish"] == seg.counts["dish"] - seg.counts["floor"]


def test_plan_from_a_scan_covers_the_dish(tmp_path, bowl_scan):
    import open3d as o3d

    _, points, _ = bowl_scan
    scan = tmp_path / "scan.pcd"
    o3d.io.write_point_cloud(str(scan), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)))
    out = tmp_path / "plan"
    code = main(["plan", "--cloud", str(scan), "--centres", "48", "--target", "0.95", "--out", str(out), "--json"])
    assert code == 0
    record = read_plan(out / "plan.json")
    assert record["summary"]["predicted_coverage"] >= 0.95
    assert np.asarray(record["dish"]["source"]["scan_to_dish"]).shape == (4, 4)
    counts = record["dish"]["source"]["segmentation"]
    assert counts["dish"] > counts["floor"] > 300  # the bowl's floor, 4 mm above the table
    assert 0.5 < record["dish"]["source"]["table_spread_mm"] < 1.0
    assert record["dish"]["source"]["smoothing"] == "local quadrics of 30 neighbours"


def test_scans_without_a_dish_are_refused(capsys, tmp_path):
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.3, 0.3, (20000, 2)), 0.5 + rng.normal(0, 0.0005, 20000)]
    fog = rng.uniform(-0.3, 0.3, (20000, 3))
    for name, points, needle in (("table.npy", table, "no dish"), ("fog.npy", fog, "no table plane"),
                                 ("tiny.npy", table[:50], "usable points"),
                                 ("line.npy", np.c_[table[:, 0], table[:, 0], table[:, 0]], "one line")):
        np.save(tmp_path / name, points)
        assert main(["plan", "--cloud", str(tmp_path / name), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1, (name, err)
    assert not (tmp_path / "o").exists()
    assert main(["plan", "--cloud", str(tmp_path / "table.npy"), "--crop", "1,2,3", "--out", str(tmp_path / "o")]) == 2
    assert "--crop" in capsys.readouterr().err
