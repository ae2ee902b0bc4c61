import numpy as np

from sponge.perception.smoothing import project_onto_local_quadrics


def _cap(n=6000, radius=0.05, seed=0):
    directions = np.random.default_rng(seed).normal(size=(4 * n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return radius * directions[directions[:, 2] > 0.5][:n]


def _off_sphere(points, radius=0.05):
    return np.abs(np.linalg.norm(points, axis=1) - radius)


def test_noise_comes_off_a_curved_surface_and_its_curvature_stays():
    cap = _cap()
    noisy = cap + np.random.default_rng(1).normal(0, 0.0005, cap.shape)
    smoothed = project_onto_local_quadrics(noisy)
    assert np.median(_off_sphere(smoothed)) < 0.4 * np.median(_off_sphere(noisy))
    # A plane fitted to 30 neighbours (~4 mm across) would sag the 5 cm sphere; the quadric does not.
    assert np.median(_off_sphere(project_onto_local_quadrics(cap))) < 2e-6
    assert np.abs(np.linalg.norm(smoothed - noisy, axis=1)).max() < 0.005  # points move along normals, a little


def test_a_plane_is_left_where_it_is_and_tiny_clouds_unchanged():
    rng = np.random.default_rng(2)
    plane = np.c_[rng.uniform(-0.05, 0.05, (2000, 2)), np.zeros(2000)] @ np.linalg.qr(rng.normal(size=(3, 3)))[0]
    assert np.abs(project_onto_local_quadrics(plane) - plane).max() < 1e-9
    few = rng.normal(size=(20, 3))
    assert np.array_equal(project_onto_local_quadrics(few), few)
    assert np.array_equal(project_onto_local_quadrics(plane, neighbours=0), plane)
