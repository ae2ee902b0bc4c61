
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


def _depth_image(points, width=320, height=240, fov_deg=50.0):
    """``render_scan``'s points (one per pixel centre) back on its pixel grid, in millimetres, and the intrinsics."""
    focal = (width / 2) / np.tan(np.radians(fov_deg) / 2)
    cx, cy = width / 2 - 0.5, height / 2 - 0.5
    u = np.rint(points[:, 0] / points[:, 2] * focal + cx).astype(int)
    v = np.rint(points[:, 1] / points[:, 2] * focal + cy).astype(int)
    depth = np.zeros((height, width), np.uint16)
    depth[v, u] = np.rint(points[:, 2] * 1000).astype(np.uint16)
    return depth, (focal, focal, cx, cy)


def _write_png(path, image):
    import open3d as o3d

    o3d.io.write_image(str(path), o3d.geometry.Image(np.ascontiguousarray(image)))


def test_a_depth_image_gives_the_scan_its_points_and_the_same_dish(tmp_path):
    import json

    from scipy.spatial import cKDTree

    from sponge.perception.depth_image import parse_intrinsics, read_depth_image
    from sponge.perception.scan import read_scan_view

    dish = make_dish("bowl")
    points, _ = render_scan(dish, eye=(0.15, -0.3, 0.5), noise=0.001, outliers=0.0, seed=1)
    depth, intrinsics = _depth_image(points)
    assert np.count_nonzero(depth) == len(points)  # one point per pixel
    _write_png(tmp_path / "depth.png", depth)
    fx, fy, cx, cy = intrinsics
    (tmp_path / "o3d.json").write_text(json.dumps({"width": 320, "height": 240,
                                                   "intrinsic_matrix": [fx, 0, 0, 0, fy, 0, cx, cy, 1]}))
    (tmp_path / "rs.json").write_text(json.dumps({"fx": fx, "fy": fy, "ppx": cx, "ppy": cy}))
    for given in (f"{fx},{fy},{cx},{cy}", str(tmp_path / "o3d.json"), str(tmp_path / "rs.json")):
        assert np.allclose(parse_intrinsics(given), intrinsics)
    back = read_depth_image(tmp_path / "depth.png", intrinsics)
    assert len(back) == len(points)
    gap, _ = cKDTree(back).query(points)
    assert gap.max() < 0.6e-3  # the millimetre steps of the depth, and no more
    # Segmented as the points themselves are: the same dish, to the millimetres of the depth's rounding.
    np.save(tmp_path / "scan.npy", points)
    from_png, png_source = read_scan_view(tmp_path / "depth.png", intrinsics=intrinsics)
    from_npy, _ = read_scan_view(tmp_path / "scan.npy")
    assert abs(png_source["segmentation"]["dish"] - len(from_npy.points)) < 0.02 * len(from_npy.points)
    assert png_source["depth_image"] == {"intrinsics": list(intrinsics), "depth_scale": 1000.0}
    out = tmp_path / "plan"
    assert main(["plan", "--cloud", str(tmp_path / "depth.png"), "--intrinsics", str(tmp_path / "o3d.json"),
                 "--centres", "48", "--target", "0.95", "--out", str(out), "--json"]) == 0
    record = read_plan(out / "plan.json")
    assert record["summary"]["predicted_coverage"] >= 0.95
    assert record["dish"]["source"]["segmentation"]["floor"] > 300
    # Another depth unit: tenths of a millimetre (--depth-scale 10000).
    _write_png(tmp_path / "fine.png", np.rint(depth.astype(float) * 10).astype(np.uint16))
    assert np.allclose(read_depth_image(tmp_path / "fine.png", intrinsics, 10000.0), back)


def test_bad_depth_images_and_intrinsics_are_refused(capsys, tmp_path):
    depth = np.zeros((24, 32), np.uint16)
    _write_png(tmp_path / "empty.png", depth)
    _write_png(tmp_path / "gray.png", np.full((24, 32), 128, np.uint8))
    depth[10:14, 10:14] = 500
    _write_png(tmp_path / "small.png", depth)
    np.save(tmp_path / "scan.npy", np.random.default_rng(0).uniform(0, 1, (100, 3)))
    (tmp_path / "none.json").write_text('{"width": 32}')
    (tmp_path / "short.json").write_text('{"intrinsic_matrix": [30, 0, 0, 0, 30]}')
    out = tmp_path / "o"
    for args, needle in ((["--cloud", str(tmp_path / "small.png")], "needs --intrinsics"),
                         (["--cloud", str(tmp_path / "gray.png"), "--intrinsics", "30,30,16,12"], "not a 16-bit"),
                         (["--cloud", str(tmp_path / "empty.png"), "--intrinsics", "30,30,16,12"], "no valid pixel"),
                         (["--cloud", str(tmp_path / "small.png"), "--intrinsics", "30,30,16"], "fx,fy,cx,cy"),
                         (["--cloud", str(tmp_path / "small.png"), "--intrinsics", "0,30,16,12"], "positive finite"),
                         (["--cloud", str(tmp_path / "small.png"), "--intrinsics", str(tmp_path / "none.json")],
                          "no camera intrinsics"),
                         (["--cloud", str(tmp_path / "small.png"), "--intrinsics", str(tmp_path / "short.json")],
                          "could not read --intrinsics"),
                         (["--cloud", str(tmp_path / "small.png"), "--intrinsics", "30,30,16,12", "--depth-scale", "-1"],
                          "--depth-scale must be"),
                         (["--cloud", str(tmp_path / "scan.npy"), "--intrinsics", "30,30,16,12"], "is for a depth image"),
                         (["--cloud", str(tmp_path / "scan.npy"), "--depth-scale", "1000"], "is for a depth image"),
                         (["--cloud", str(tmp_path / "small.png"), "--intrinsics", "30,30,16,12", "--segmented"],
                          "leave out --segmented"),
                         (["--cloud", str(tmp_path / "small.png"), "--intrinsics", "30,30,16,12", "--camera-pos",
                           "0,0,1"], "leave out --camera-pos"),
                         (["--dish", "bowl", "--intrinsics", "30,30,16,12"], "describe a --cloud file")):
        assert main(["plan", *args, "--out", str(out)]) == 2, args
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1, (args, err)
    assert not out.exists()


def test_an_after_photo_by_the_scans_sensor_says_what_to_wipe_again(tmp_path, capsys):
    from sponge.perception.depth_image import read_depth_image

    dish = make_dish("bowl")
    points, _ = render_scan(dish, eye=(0.15, -0.3, 0.5), noise=0.001, outliers=0.0, seed=1)
    depth, intrinsics = _depth_image(points)
    _write_png(tmp_path / "depth.png", depth)
    first = tmp_path / "first"
    assert main(["plan", "--cloud", str(tmp_path / "depth.png"), "--intrinsics", ",".join(map(str, intrinsics)),
                 "--centres", "48", "--target", "0.95", "--out", str(first)]) == 0
    record = read_plan(first / "plan.json")
    # The photo after wiping: the marker left on the half of the dish at x > 0 (the plan's frame), as the
    # sensor sees it: every depth pixel coloured by where its point lies on the dish.
    scan_to_dish = np.asarray(record["dish"]["source"]["scan_to_dish"])
    v, u = np.nonzero(depth)
    seen = read_depth_image(tmp_path / "depth.png", intrinsics)  # the same pixels, in the same order
    on_dish = seen @ scan_to_dish[:3, :3].T + scan_to_dish[:3, 3]
    photo = np.full(depth.shape + (3,), 200, np.uint8)
    photo[v[on_dish[:, 0] > 0], u[on_dish[:, 0] > 0]] = (30, 60, 220)  # blue marker
    _write_png(tmp_path / "after.png", photo)
    again = tmp_path / "again"
    assert main(["replan", "--plan", str(first / "plan.json"), "--after", str(tmp_path / "after.png"),
                 "--out", str(again), "--json"]) == 0
    second = read_plan(again / "plan.json")
    x = np.asarray(record["cloud"]["points"])[:, 0]
    counts = second["replanned_from"]["photo_points"]
    assert counts["outside_photo"] == 0 and counts["clean"] + counts["marked"] == len(x)
    assert counts["marked"] == pytest.approx((x > 0).sum(), rel=0.03)  # the half with the marker, as the photo shows it
    positions = np.asarray([w["position"] for w in second["waypoints"]])
    assert len(positions) and np.all(positions[:, 0] > -0.03)  # pressed where the marker is (and the sponge's reach)
    assert len(second["waypoints"]) < len(record["waypoints"])
    for args, needle in ((["--after", str(tmp_path / "after.png"), "--clean", "x.npy"], "exactly one"),
                         (["--clean", str(tmp_path / "x.npy"), "--photo-intrinsics", "1,1,1,1"], "for an --after"),
                         (["--after", str(tmp_path / "nothing.png")], "does not exist"),
                         (["--after", str(tmp_path / "after.png"), "--photo-intrinsics", "30,30,-5000,-5000"],
                          "no point of the plan's cloud")):
        assert main(["replan", "--plan", str(first / "plan.json"), *args, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1, (args, err)
    assert not (tmp_path / "o").exists()
    from sponge.check.image_coverage import clean_from_photo
    from sponge.exceptions import InputError

    moved = {**record, "dish": {**record["dish"], "source": {**record["dish"]["source"], "camera_position": [0, 0, 1]}}}
    with pytest.raises(InputError, match="--camera-pos"):  # its points are not in the sensor's frame
        clean_from_photo(moved, tmp_path / "after.png")
    simulated = tmp_path / "sim"
    assert main(["plan", "--dish", "bowl", "--points", "512", "--centres", "16", "--target", "0.5",
                 "--out", str(simulated)]) == 0
    assert main(["replan", "--plan", str(simulated / "plan.json"), "--after", str(tmp_path / "after.png"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "made from a scan" in capsys.readouterr().err
