"""The project's one pixel convention: project and back-project are inverses."""

from __future__ import annotations

import numpy as np

from fruitmap.geometry.camera import back_project, pixel_directions, project

K = np.array([[600.0, 0, 320.0], [0, 610.0, 240.0], [0, 0, 1]])


def test_principal_point_pixel_looks_along_the_optical_axis():
    np.testing.assert_allclose(pixel_directions(K, 320, 240), [0, 0, 1])


def test_back_projected_pixels_project_back_to_their_centres():
    T_world_camera = np.eye(4)
    T_world_camera[:3, 3] = [0.1, -0.2, 0.3]
    depth = np.zeros((480, 640), np.float32)
    depth[100:110, 200:205] = 0.7
    points = back_project(K, T_world_camera, depth)
    uv, z = project(K, np.linalg.inv(T_world_camera), points)
    v, u = np.nonzero(depth)
    np.testing.assert_allclose(uv, np.stack([u, v], axis=1), atol=1e-9)
    np.testing.assert_allclose(z, 0.7, atol=1e-6)


def test_look_at_points_the_optical_axis_at_the_target():
    from fruitmap.geometry.camera import look_at

    eye, target = np.array([0.0, -0.5, 1.0]), np.array([0.1, 0.0, 1.2])
    T_world_camera = look_at(eye, target)
    R = T_world_camera[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    uv, _ = project(K, np.linalg.inv(T_world_camera), target[None])
    np.testing.assert_allclose(uv[0], K[:2, 2], atol=1e-9)
    assert R[:, 1] @ [0.0, 0.0, 1.0] < 0  # image down (+y) points down in the world
