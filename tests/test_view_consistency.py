"""Submap points that the views contradict are dropped; the fruit's own points are kept."""

from __future__ import annotations

import numpy as np
import pytest
from completer_fixtures import SPHERE_CENTRE, SPHERE_RADIUS_M, sphere_input, with_background

from fruitmap.completer.view_consistency import contradicted_points
from fruitmap.geometry.camera import back_project

# Outcomes rest on floating-point fits, training or fusion: run again on another numeric path.
pytestmark = pytest.mark.numeric


def test_fruit_points_stay_and_contradicted_points_go():
    inp = sphere_input(n_points=400, views=2)
    views = [with_background(view) for view in inp.views]
    fruit = inp.points_world
    assert contradicted_points(fruit, views).mean() < 0.01

    # In free space between the cameras and the fruit: both views see through it.
    free = SPHERE_CENTRE + np.array([[0.0, -0.06, 0.0], [0.01, -0.1, 0.005]])
    # On the wall beside the fruit: seen, but not in the fruit's mask.
    wall = back_project(views[0].K, views[0].T_world_camera, views[0].depth_m, ~views[0].mask)
    wall = wall[np.linalg.norm(wall - SPHERE_CENTRE, axis=1) < 0.2][:50]
    # Behind the fruit: hidden in both views, so no view can contradict it.
    hidden = SPHERE_CENTRE + np.array([[0.0, 0.5 * SPHERE_RADIUS_M, 0.0]])

    assert contradicted_points(free, views).all()
    assert len(wall) == 50 and contradicted_points(wall, views).all()
    assert not contradicted_points(hidden, views).any()


def test_points_outside_every_crop_get_no_vote():
    inp = sphere_input(n_points=50, views=2)
    far_away = SPHERE_CENTRE + np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert not contradicted_points(far_away, inp.views).any()
    assert not contradicted_points(far_away, []).any()
