import numpy as np
import pytest
from conftest import random_upward_normal

from sponge.sim.frames import in_frame_of_each, in_frames, tool_rotation, tool_rotations


def test_tool_rotation_is_a_frame_on_the_normal():
    rng = np.random.default_rng(0)
    for _ in range(50):
        normal = random_upward_normal(rng)
        rotation = tool_rotation(normal, rng.uniform(-np.pi, np.pi))
        assert np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)
        assert np.allclose(rotation[:, 2], normal)


def test_yaw_turns_the_long_axis_about_the_normal():
    normal = np.array([0.3, -0.2, 0.9])
    normal /= np.linalg.norm(normal)
    base = tool_rotation(normal, 0.0)
    turned = tool_rotation(normal, np.radians(40))
    assert np.degrees(np.arccos(base[:, 0] @ turned[:, 0])) == pytest.approx(40)
    assert np.allclose(tool_rotation([0, 0, 1], 0.0), np.eye(3))
    # Smooth in the normal: nearby normals give nearby frames.
    nearby = tool_rotation(normal + [1e-4, 0, 0], 0.0)
    assert np.abs(nearby - base).max() < 1e-3


def test_tool_rotations_of_many_are_each_tool_rotation():
    rng = np.random.default_rng(5)
    normals = rng.normal(size=(50, 3))
    normals[:3] = [[0, 0, 1], [0, 0, -1], [0, 0, 0.5]]  # the straight-up and straight-down cases
    yaws = rng.uniform(-np.pi, np.pi, 50)
    many = tool_rotations(normals, yaws)
    assert many.shape == (50, 3, 3)
    assert np.allclose(many, [tool_rotation(n, y) for n, y in zip(normals, yaws)], atol=1e-12)


def test_in_frames_is_each_frame_product():
    rng = np.random.default_rng(6)
    vectors, rotations = rng.normal(size=(40, 3)), tool_rotations(rng.normal(size=(7, 3)), rng.uniform(-3, 3, 7))
    framed = in_frames(vectors, rotations)
    assert framed.shape == (40, 7, 3)
    assert np.allclose(framed, np.stack([vectors @ r for r in rotations], axis=1), atol=1e-12)
    pairs = rng.integers(0, 40, 30), rng.integers(0, 7, 30)  # (vector, frame) pairs: the same numbers, to the bit
    assert np.array_equal(in_frame_of_each(vectors[pairs[0]], rotations[pairs[1]]), framed[pairs])
