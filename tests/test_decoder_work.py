"""Decoder work per completion and the benchmark's floor: counted exactly, summarised right."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from completer_fixtures import sphere_input, train_tiny_prior

from fruitmap.completer.decoder_work import DecoderWork, counting
from fruitmap.completer.decoding import BoundSdf, evaluate_sdf, evaluate_sdf_values
from fruitmap.evaluation.completer_benchmark import CaseInfo, CaseRun, decoder_floor, floor_lines
from fruitmap.evaluation.decoder_floor import DecoderRates, combined, decoder_rates


@pytest.fixture(scope="module")
def prior(tmp_path_factory):
    return train_tiny_prior(tmp_path_factory.mktemp("prior") / "tiny.pt")


def test_every_decoder_path_is_counted_once(prior):
    points = np.random.default_rng(0).uniform(-0.02, 0.02, (300, 3))
    latent = prior.latent_mean
    with counting() as work:
        bound = BoundSdf(prior.decoder, latent)
        bound.values(points)
        bound.samples(points[:100])
        evaluate_sdf_values(prior.decoder, points[:50], latent)
        evaluate_sdf(prior.decoder, points[:20], latent)
        bound.values(points[:0])  # nothing decoded, nothing counted
    assert work == DecoderWork(
        forward_points=350, jacobian_points=120, forward_calls=2, jacobian_calls=2
    )


def test_counts_stay_in_their_block_and_their_thread(prior):
    points = np.zeros((10, 3))
    BoundSdf(prior.decoder, prior.latent_mean).values(points)  # outside: counted nowhere
    with counting() as outer:
        with counting() as inner:
            BoundSdf(prior.decoder, prior.latent_mean).values(points)
        other = threading.Thread(
            target=BoundSdf(prior.decoder, prior.latent_mean).values, args=(points,)
        )
        other.start()
        other.join()
    assert inner.forward_points == 10 and outer.forward_points == 0


@pytest.mark.numeric
def test_a_completion_reports_its_decoder_work(prior):
    from fruitmap.completer.pipeline import complete

    result = complete(sphere_input(), prior)
    work = result.decoder_work
    assert work.forward_points > 0 and work.jacobian_points > 0
    assert work.forward_calls > 0 and work.jacobian_calls > 0


def test_large_batch_rates_are_positive_and_combine(prior):
    rates = decoder_rates(prior, batch=500, repeats=2)
    assert rates.forward_us_per_point > 0 and rates.jacobian_us_per_point > 0
    both = combined(DecoderRates(1.0, 3.0, 10), DecoderRates(2.0, 5.0, 10))
    assert (both.forward_us_per_point, both.jacobian_us_per_point) == (1.5, 4.0)


def _run(case: str, time_s: float, forward: int, jacobian: int, variant="full") -> CaseRun:
    info = CaseInfo("strawberry", case, 0, 0.5, "procedural", 100, 5)
    work = DecoderWork(forward, jacobian, 10, 2).to_json()
    return CaseRun(info, variant, time_s, decoder_work=work)


def test_the_floor_is_the_work_at_the_rates_and_the_ratio_its_multiple():
    rates = {"strawberry": DecoderRates(1.0, 2.0, 20_000)}  # us per point
    runs = [
        _run("a", 0.3, 100_000, 50_000),  # floor 0.2 s
        _run("b", 0.5, 100_000, 100_000),  # floor 0.3 s
        _run("c", 0.9, 300_000, 100_000),  # floor 0.5 s
        _run("a", 9.9, 1, 1, variant="points_only"),  # not the full method: ignored
    ]
    (floor,) = decoder_floor(runs, rates).values()
    assert floor.cases == 3
    assert floor.median_floor_s == pytest.approx(0.3)
    assert floor.ratio == pytest.approx(0.5 / 0.3)
    assert floor.median_case_ratio == pytest.approx(0.5 / 0.3)  # 1.5, 1.67, 1.8
    assert floor.median_forward_points == 100_000 and floor.median_calls == 12
    assert "median time / floor = 1.67" in floor_lines({"strawberry": floor})
    assert decoder_floor(runs, {}) == {} and floor_lines({}) == ""
