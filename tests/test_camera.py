import numpy as np
import pytest
import trimesh

from sponge.exceptions import InputError
from sponge.geometry.dishes import make_dish
from sponge.perception.camera import CameraSpec, capture, look


def test_cloud_lies_on_the_visible_surface(bowl, bowl_cloud):
    cloud = bowl_cloud
    assert cloud.points.shape == (2048, 3) and cloud.normals.shape == (2048, 3)
    _, distance, _ = trimesh.proximity.closest_point(bowl.mesh, cloud.points)
    assert distance.max() < 1e-4
    # A top-down camera never sees the outside bottom of the bowl.
    assert cloud.points[:, 2].min() > bowl.source["params"]["thickness"] - 1e-4


def test_normals_are_estimated_unit_and_face_the_camera(bowl_cloud):
    cloud = bowl_cloud
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1.0)
    to_camera = cloud.camera_position - cloud.points
    assert np.all(np.sum(cloud.normals * to_camera, axis=1) > 0)
    # On the flat bottom, the estimated normal is vertical.
    floor = np.hypot(cloud.points[:, 0], cloud.points[:, 1]) < 0.02
    assert floor.sum() > 20
    assert np.degrees(np.arccos(cloud.normals[floor, 2])).max() < 5


def test_normals_come_from_the_cloud_not_the_mesh(bowl, bowl_cloud):
    # Estimated normals are smooth across mesh facets: they differ a little from face normals.
    _, _, face = trimesh.proximity.closest_point(bowl.mesh, bowl_cloud.points)
    face_normals = bowl.mesh.face_normals[face]
    angle = np.degrees(np.arccos(np.clip(np.sum(face_normals * bowl_cloud.normals, axis=1), -1, 1)))
    assert 0.01 < np.median(angle) < 10


def test_point_count_area_and_errors():
    plate = make_dish("plate")
    small = capture(plate, n_points=500)
    big = capture(plate, n_points=3000)
    assert len(small) == 500 and len(big) == 3000
    # The same visible area either way.
    assert small.point_area * 500 == pytest.approx(big.point_area * 3000, rel=1e-6)
    # Plate seen from above: about pi r^2 plus the slope of its rim.
    assert 0.95 * np.pi * 0.13**2 < big.point_area * 3000 < 1.2 * np.pi * 0.13**2
    with pytest.raises(InputError, match="points"):
        capture(plate, n_points=10**7)
    close = capture(plate, n_points=500, camera=CameraSpec(height=0.05))  # too close to see it whole: rises
    assert close.camera_position[2] > 0.3 and close.point_area * 500 == pytest.approx(small.point_area * 500, rel=0.02)
    assert capture(plate, n_points=500).points.tolist() == small.points.tolist()  # deterministic
    # One look thins to any count: the very clouds ``capture`` makes, and every point seen where more are asked.
    view = look(plate)
    for n, cloud in ((500, small), (3000, big)):
        again = view.cloud(n)
        assert np.array_equal(again.points, cloud.points) and np.array_equal(again.normals, cloud.normals)
        assert again.point_area == cloud.point_area
    every = view.cloud(len(view) + 10)
    assert len(every) == len(view) and every.point_area * len(every) == pytest.approx(big.point_area * 3000)


def _angles(a, b):
    return np.degrees(np.arccos(np.clip(np.abs(np.sum(a * b, axis=1)), 0, 1)))


def test_a_cloud_files_normals_are_the_cameras_at_its_density_and_nearer_them_when_sparser(bowl):
    import open3d as o3d

    from sponge.perception.cloud_io import estimate_normals, view_from_points

    view = look(bowl)
    # As dense as the camera's view (a point per pixel): the camera's own normals.
    assert np.percentile(_angles(estimate_normals(view.points), view.normals), 99.9) < 0.5
    # A sparse file (4096 points, no normals): 30 neighbours would reach ~9 mm and smooth the rim;
    # the nearest within 4 mm (at least 8) stay closer to the normals the models were trained on.
    sparse = view.cloud(4096)
    smoothed = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sparse.points))
    smoothed.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(0.012, 30))
    ours = view_from_points(sparse.points)
    assert np.array_equal(ours.points, sparse.points)
    ours_off = _angles(ours.normals, sparse.normals)
    smoothed_off = _angles(np.asarray(smoothed.normals), sparse.normals)
    assert np.percentile(ours_off, 99) < 0.7 * np.percentile(smoothed_off, 99)
    assert np.percentile(ours_off, 90) < np.percentile(smoothed_off, 90)
    assert np.all(np.sum(ours.normals * (ours.camera_position - ours.points), axis=1) > 0)


def test_a_dense_noisy_cloud_file_is_smoothed_onto_the_dish(bowl, tmp_path):
    import trimesh

    from sponge.perception.cloud_io import read_cloud_view, view_from_points

    view = look(bowl)
    rays = view.points - view.camera_position
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    noisy = view.points + rays * np.random.default_rng(0).normal(0, 0.001, (len(rays), 1))  # 1 mm along the rays
    np.save(tmp_path / "noisy.npy", noisy)
    read, source = read_cloud_view(tmp_path / "noisy.npy", camera_position=view.camera_position)
    assert source["smoothing"] == "local quadrics of 30 neighbours"
    query = trimesh.proximity.ProximityQuery(bowl.mesh)
    before, after = np.abs(query.signed_distance(noisy)), np.abs(query.signed_distance(read.points))
    assert np.median(after) < 0.5 * np.median(before)
    # The rough surface's normals scatter (6 degrees off the exact ones, median); the smoothed one's 4.
    rough = view_from_points(noisy, camera_position=view.camera_position)
    assert np.median(_angles(read.normals, view.normals)) < 0.75 * np.median(_angles(rough.normals, view.normals))
