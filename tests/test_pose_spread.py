"""The pose spread of a completion (completer/pose_spread.py): which fits count, the angles and
distances it reports, its codecs, and what a real completion reports with it."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from completer_fixtures import SPHERE_CENTRE, sphere_input, train_tiny_prior

from fruitmap.completer.pose_spread import PoseSpread, equally_good_fits, pose_spread
from fruitmap.completer.residual_block import FitState
from fruitmap.completer.size_spread import COST_TOLERANCE, RestartFits
from fruitmap.geometry import sim3, so3
from fruitmap.rpc.pose_spread_codec import pose_spread_from_proto, pose_spread_to_proto

CENTRE = np.array([0.0, 0.0, 1.0])


def _fit(tilt_deg: float, cost: float, shift_m: float = 0.0):
    R = so3.exp([np.radians(tilt_deg), 0.0, 0.0])
    T_world_object = sim3.from_parts(1.0, R, CENTRE + np.array([shift_m, 0.0, 0.0]))
    return SimpleNamespace(state=FitState(sim3.inverse(T_world_object), np.zeros(1)), cost=cost)


def test_the_spread_spans_the_equally_good_fits_plausible_or_not():
    near = 1.0 + 0.5 * COST_TOLERANCE
    fits = [
        _fit(0.0, 1.0),  # kept
        _fit(20.0, near, shift_m=0.004),
        _fit(80.0, near),  # lying: implausible for a fruit, but the data allow it
        _fit(50.0, 1.0 + 2 * COST_TOLERANCE, shift_m=0.05),  # too costly: left out
    ]
    assert equally_good_fits(fits, 0) == [0, 1, 2]
    spread = pose_spread(RestartFits(fits, 0, {}), max_axis_spread_deg=30.0)
    assert spread.fits == 3
    assert spread.axis_spread_deg == pytest.approx(80.0)
    assert spread.centre_spread_m == pytest.approx(0.004)
    assert not spread.axis_determined
    assert pose_spread(RestartFits(fits, 0, {}), max_axis_spread_deg=85.0).axis_determined


def test_the_spread_is_measured_from_the_kept_fit():
    fits = [_fit(40.0, 1.05), _fit(0.0, 1.0), _fit(10.0, 1.02)]
    spread = pose_spread(RestartFits(fits, 1, {}), max_axis_spread_deg=30.0)
    assert spread.fits == 3 and spread.axis_spread_deg == pytest.approx(40.0)


def test_one_fit_no_spread_and_no_equal_fit_a_spread_of_zero():
    assert pose_spread(None, 30.0) is None
    assert pose_spread(RestartFits([_fit(0.0, 1.0)], 0, {}), 30.0) is None
    ruled_out = RestartFits([_fit(0.0, 1.0), _fit(60.0, 5.0)], 0, {})
    assert pose_spread(ruled_out, 30.0) == PoseSpread(0.0, 0.0, 1, True)


def test_json_and_proto_round_trips_keep_every_field():
    spread = PoseSpread(axis_spread_deg=42.5, centre_spread_m=0.0125, fits=4, axis_determined=False)
    assert PoseSpread.from_json(spread.to_json()) == spread
    back = pose_spread_from_proto(pose_spread_to_proto(spread))
    assert back == dataclasses.replace(back, axis_spread_deg=pytest.approx(42.5))
    assert (back.fits, back.axis_determined) == (4, False)


# ---------------------------------------------------------------- in a completion


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    return train_tiny_prior(tmp_path_factory.mktemp("prior") / "strawberry.pt")


@pytest.mark.numeric
def test_the_probe_reports_a_spread_and_keeps_the_first_fit(prior):
    from fruitmap.completer.pipeline import complete

    plain = complete(sphere_input(restart_below_coverage=0.0, spread_below_coverage=0.0), prior)
    probed = complete(
        sphere_input(restart_below_coverage=0.0, spread_below_coverage=1.0, restart_rotations=3),
        prior,
    )
    assert plain.pose_spread is None
    spread = probed.pose_spread
    assert spread is not None and 1 <= spread.fits <= 4
    assert 0.0 <= spread.axis_spread_deg <= 180.0 and spread.centre_spread_m >= 0.0
    # Measuring the spread never changes the answer: the same fit, bit for bit.
    np.testing.assert_array_equal(probed.T_world_object, plain.T_world_object)
    np.testing.assert_array_equal(probed.vertices_world, plain.vertices_world)
    assert "rotations, kept" not in probed.status_message


@pytest.mark.numeric
def test_an_undetermined_axis_is_said_in_the_status_message(prior):
    from fruitmap.completer.pipeline import complete

    # With no angle allowed, any second fit as good as the kept one leaves the axis open.
    inp = sphere_input(spread_below_coverage=1.0, restart_rotations=3, max_axis_spread_deg=0.0)
    result = complete(inp, prior)
    spread = result.pose_spread
    assert spread.axis_determined == (spread.axis_spread_deg == 0.0)
    assert ("axis undetermined" in result.status_message) == (not spread.axis_determined)


@pytest.mark.numeric
def test_a_given_start_is_not_probed(prior):
    from fruitmap.completer.pipeline import complete

    start = sim3.from_parts(1.0, np.eye(3), SPHERE_CENTRE)
    result = complete(sphere_input(spread_below_coverage=1.0), prior, start_T_world_object=start)
    assert result.pose_spread is None


def _result(spread: PoseSpread | None):
    from fruitmap.completer.types import CompletionResult, CompletionStatus
    from fruitmap.geometry.fruit_size import FruitSize

    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float32) * 0.03
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int32)
    return CompletionResult(
        species="strawberry",
        T_world_object=np.eye(4),
        scale=1.0,
        latent=np.zeros(4),
        vertices_world=vertices,
        faces=faces,
        status=CompletionStatus.CONVERGED,
        status_message="LM converged",
        iterations=3,
        converged=True,
        term_costs={"surface": 1.0},
        cost_history=[2.0, 1.0],
        timings={"total_s": 0.1},
        size=FruitSize(0.03, 0.03, 4.5e-6, True),
        pose_spread=spread,
    )


SPREAD = PoseSpread(axis_spread_deg=61.0, centre_spread_m=0.004, fits=3, axis_determined=False)


@pytest.mark.parametrize("spread", [SPREAD, None], ids=["spread", "one fit"])
def test_the_spread_travels_through_grpc_and_the_mapper_checkpoint(spread):
    import json

    from fruitmap.completer.request_codec import response_from_result, result_from_response
    from fruitmap.mapper.persistence import _result_from, _result_meta

    result = _result(spread)
    response = response_from_result(result)
    assert response.HasField("pose_spread") == (spread is not None)
    back = result_from_response(response).pose_spread
    assert (back is None) == (spread is None)
    if spread is not None:
        assert (back.fits, back.axis_determined) == (3, False)
        assert back.axis_spread_deg == pytest.approx(61.0)
    meta = json.loads(json.dumps(_result_meta(result)))
    assert _result_from(meta, result.vertices_world, result.faces).pose_spread == spread
    meta.pop("pose_spread")  # a checkpoint written before the spread existed
    assert _result_from(meta, result.vertices_world, result.faces).pose_spread is None


@pytest.mark.numeric
def test_a_request_out_of_budget_for_the_spread_keeps_its_fit(prior, monkeypatch):
    import fruitmap.completer.pipeline as pipeline
    from fruitmap.errors import ResourceExhaustedError

    plain = pipeline.complete(
        sphere_input(restart_below_coverage=0.0, spread_below_coverage=0.0), prior
    )
    meshed = []
    mesh = pipeline._mesh
    monkeypatch.setattr(pipeline, "_mesh", lambda *a: meshed.append(1) or mesh(*a))

    def stop_check():  # the worker's budget runs out once the fit is meshed
        if meshed:
            raise ResourceExhaustedError("budget", reason="WORK_BUDGET_EXCEEDED")

    inp = sphere_input(restart_below_coverage=0.0, spread_below_coverage=1.0)
    result = pipeline.complete(inp, prior, stop_check=stop_check)
    assert result.pose_spread is None and "pose spread not measured" in result.status_message
    np.testing.assert_array_equal(result.T_world_object, plain.T_world_object)
    # Out of budget before the answer is fitted, the request still fails.
    meshed.append(1)
    with pytest.raises(ResourceExhaustedError):
        pipeline.complete(inp, prior, stop_check=stop_check)


def _completed_submap(spread: PoseSpread | None):
    from fruitmap.mapper.map.fruit_submap import FruitStatus

    return SimpleNamespace(
        fruit_id=7, species="strawberry", status=FruitStatus.COMPLETED, status_message="",
        sightings=4, result=_result(spread),
    )  # fmt: skip


def test_the_mapper_inventory_carries_the_spread():
    from fruitmap.mapper.servicer import _pose_spread_cells, fruit_to_proto

    message = fruit_to_proto("robot-1", _completed_submap(SPREAD), include_mesh=False)
    back = pose_spread_from_proto(message.pose_spread)
    assert (back.fits, back.axis_determined) == (3, False) and message.HasField("size")
    alone = fruit_to_proto("robot-1", _completed_submap(None), include_mesh=False)
    assert not alone.HasField("pose_spread")
    # The CSV export's columns axis_spread_deg, axis_determined (empty with one fit).
    assert _pose_spread_cells(SPREAD.to_json()) == ["61", "false"]
    assert _pose_spread_cells(None) == ["", ""]
