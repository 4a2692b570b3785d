"""The uncertainty model: its fit, its coverage, its record in a checkpoint, and which
designs ``select verify`` simulates. Plain numpy."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from designrl.config.loading import load_config
from designrl.config.schema import CalibrationFit
from designrl.errors import UsageError
from designrl.rl.network import QNetwork
from designrl.rl.uncertainty import (
    UncertaintyModel,
    calibration_draw,
    course_step,
    coverage,
    fit_uncertainty,
    terminal_estimates,
)
from designrl.select.verify import Candidate, most_hopeful
from designrl.sim.factory import make_design_space


def test_coverage_by_hand() -> None:
    within_1, within_2 = coverage([0, 0, 0, 0], [1, 1, 1, 1], [0.5, -1.5, 2.5, 1.0])
    assert (within_1, within_2) == (0.5, 0.75)


def test_the_fit_recovers_a_known_error_model() -> None:
    """Errors drawn with std sqrt((2 spread)^2 + 0.5^2 + (12 step)^2): the fit finds scale
    2, floor 0.5, step_scale 12, and the fitted std covers about 68 % and 95 %."""
    rng = np.random.default_rng(0)
    spreads = rng.uniform(0, 0.5, 4000)
    steps = rng.uniform(0, 0.15, 4000)
    estimates = rng.uniform(0, 8, 4000)
    simulated = estimates + rng.normal(0, np.sqrt((2 * spreads) ** 2 + 0.25 + (12 * steps) ** 2))
    model = fit_uncertainty(estimates, spreads, steps, simulated, courses=100)
    assert model.scale == pytest.approx(2.0, rel=0.1)
    assert model.step_scale == pytest.approx(12.0, rel=0.1)
    # The floor alone is weakly determined where the other two terms dominate; the std it
    # gives is what matters, and it matches the true one everywhere in the range.
    for spread, step in [(0, 0), (0, 0.15), (0.25, 0.05), (0.5, 0.15)]:
        true = np.sqrt((2 * spread) ** 2 + 0.25 + (12 * step) ** 2)
        assert model.std(spread, step) == pytest.approx(true, rel=0.15)
    assert model.within_1std == pytest.approx(0.683, abs=0.03)
    assert model.within_2std == pytest.approx(0.954, abs=0.02)
    assert (model.courses, model.designs) == (100, 4000)


def test_errors_that_do_not_grow_with_the_step_get_no_step_term() -> None:
    """The old model's world (std sqrt((2 spread)^2 + 0.5^2) on every course): the fitted
    std hardly moves with the step, where errors that grow with it (above) make it grow
    fourfold."""
    rng = np.random.default_rng(2)
    spreads = rng.uniform(0, 2, 4000)
    steps = rng.uniform(0, 0.15, 4000)
    simulated = rng.normal(0, np.hypot(2 * spreads, 0.5))
    model = fit_uncertainty(np.zeros(4000), spreads, steps, simulated, courses=100)
    assert model.std(0, 0) == pytest.approx(0.5, rel=0.15)
    assert model.std(0, 0.15) == pytest.approx(0.5, rel=0.15)


def test_without_a_useful_spread_the_fit_falls_back_on_the_floor() -> None:
    rng = np.random.default_rng(1)
    spreads = rng.uniform(0, 1, 2000)
    simulated = rng.normal(0, 1.5, 2000)  # errors unrelated to the spread (and no step)
    model = fit_uncertainty(np.zeros(2000), spreads, np.zeros(2000), simulated, courses=10)
    assert model.scale < 0.3 and model.floor == pytest.approx(1.5, rel=0.1)


def test_the_banded_fit_recovers_an_error_that_peaks_in_the_middle() -> None:
    """Errors whose std peaks at mid-height steps and falls above (as on block courses: a
    block about a wheel's radius tall stops a design sometimes, a taller one nearly
    always): one floor per band recovers each, where a term growing with the step cannot."""
    rng = np.random.default_rng(3)
    steps = rng.uniform(0, 0.15, 6000)
    spreads = rng.uniform(0, 0.05, 6000)
    truth = np.select([steps < 0.03, steps < 0.06, steps < 0.10], [0.3, 0.6, 1.8], 1.2)
    simulated = rng.normal(0, truth)
    model = fit_uncertainty(np.zeros(6000), spreads, steps, simulated, 100, (0.03, 0.06, 0.10))
    assert model.band_edges == (0.03, 0.06, 0.10) and model.scale < 3
    assert model.band_floors == pytest.approx((0.3, 0.6, 1.8, 1.2), rel=0.08)
    assert (model.floor, model.step_scale) == (0.0, 0.0)
    assert model.within_1std == pytest.approx(0.683, abs=0.03)
    assert model.within_2std == pytest.approx(0.954, abs=0.02)
    # A step on an edge belongs to the band above it.
    assert model.band_floor(0.0299) == model.band_floors[0]
    assert model.band_floor(0.03) == model.band_floors[1]
    assert model.std(0, 0.2) == pytest.approx(model.band_floors[3])
    step_model = fit_uncertainty(np.zeros(6000), spreads, steps, simulated, 100)
    tall = steps >= 0.10
    # Against the truth on the tallest steps: the step term over-covers there.
    _, banded_2 = coverage(
        np.zeros(tall.sum()), [model.std(0, h) for h in steps[tall]], simulated[tall]
    )
    _, linear_2 = coverage(
        np.zeros(tall.sum()), [step_model.std(0, h) for h in steps[tall]], simulated[tall]
    )
    assert abs(banded_2 - 0.954) < 0.03 < abs(linear_2 - 0.954)


def test_a_band_without_samples_takes_its_neighbours_floor() -> None:
    """Samples below 3 cm and at 6-10 cm only: the 3-6 cm band lies as near to both and
    takes the lower one's floor, the band above 10 cm its only neighbour's."""
    rng = np.random.default_rng(4)
    steps = np.concatenate([rng.uniform(0, 0.03, 500), rng.uniform(0.06, 0.10, 500)])
    simulated = rng.normal(0, np.where(steps < 0.03, 0.3, 1.2))
    model = fit_uncertainty(
        np.zeros(1000), np.zeros(1000), steps, simulated, 10, (0.03, 0.06, 0.10)
    )
    low, between, mid, above = model.band_floors
    assert low == pytest.approx(0.3, rel=0.1) and mid == pytest.approx(1.2, rel=0.1)
    assert between == low and above == mid


def _laplace_bands(seed: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps, spreads and errors whose scale peaks at mid-height steps, drawn from a Laplace
    distribution: heavier-tailed than a Gaussian, as the simulator's are (a rare stuck trial)."""
    rng = np.random.default_rng(seed)
    steps = rng.uniform(0, 0.15, n)
    spreads = rng.uniform(0, 0.05, n)
    scale = np.select([steps < 0.03, steps < 0.06, steps < 0.10], [0.3, 0.6, 1.8], 1.2)
    return steps, spreads, rng.laplace(0, scale)


def test_the_coverage_fit_gives_a_heavy_tailed_error_its_gaussian_share_in_every_band() -> None:
    """Laplace errors: the likelihood fit's std is the error's true one, and so covers about
    76 % within 1 std (1 - exp(-sqrt 2)); the coverage fit sets each band's floor so that
    68.3 % of its samples lie within 1 std, and on a fresh draw 68 % do, with about 90 %
    within 2 (within 10 points of a Gaussian's 95 %)."""
    edges = (0.03, 0.06, 0.10)
    steps, spreads, errors = _laplace_bands(5, 8000)
    likely = fit_uncertainty(np.zeros(8000), spreads, steps, errors, 100, edges)
    covering = fit_uncertainty(
        np.zeros(8000), spreads, steps, errors, 100, edges, CalibrationFit.coverage
    )
    assert (likely.fit, covering.fit) == (CalibrationFit.likelihood, CalibrationFit.coverage)
    assert covering.scale == likely.scale  # only the floors are set again
    assert likely.within_1std == pytest.approx(0.757, abs=0.02)
    band = np.searchsorted(edges, steps, side="right")
    for b in range(4):
        m = band == b
        stds = [covering.std(float(s), float(h)) for s, h in zip(spreads[m], steps[m], strict=True)]
        within_1, _ = coverage(np.zeros(m.sum()), stds, errors[m])
        # Exactly the smallest floor that covers the share: a hair less covers less.
        assert within_1 >= 0.6827
        narrower = [
            np.hypot(covering.scale * s, 0.999 * covering.band_floors[b]) for s in spreads[m]
        ]
        assert coverage(np.zeros(m.sum()), narrower, errors[m])[0] < 0.6827
    steps, spreads, errors = _laplace_bands(6, 8000)  # fresh samples of the same error
    stds = [covering.std(float(s), float(h)) for s, h in zip(spreads, steps, strict=True)]
    within_1, within_2 = coverage(np.zeros(8000), stds, errors)
    assert within_1 == pytest.approx(0.683, abs=0.02) and within_2 == pytest.approx(0.90, abs=0.02)


def test_the_coverage_fit_without_bands_sets_the_one_floor_and_keeps_the_step_term() -> None:
    rng = np.random.default_rng(7)
    steps = rng.uniform(0, 0.15, 4000)
    errors = rng.laplace(0, np.hypot(0.4, 8 * steps))
    likely = fit_uncertainty(np.zeros(4000), np.zeros(4000), steps, errors, 100)
    covering = fit_uncertainty(
        np.zeros(4000), np.zeros(4000), steps, errors, 100, (), CalibrationFit.coverage
    )
    assert covering.step_scale == likely.step_scale and covering.band_floors == ()
    assert covering.floor < likely.floor
    assert covering.within_1std == pytest.approx(0.683, abs=0.002)


def test_the_coverage_fit_fills_a_band_without_samples_from_its_neighbour() -> None:
    rng = np.random.default_rng(8)
    steps = np.concatenate([rng.uniform(0, 0.03, 500), rng.uniform(0.06, 0.10, 500)])
    errors = rng.laplace(0, np.where(steps < 0.03, 0.3, 1.2))
    model = fit_uncertainty(
        np.zeros(1000), np.zeros(1000), steps, errors, 10, (0.03, 0.06, 0.10), "coverage"
    )
    low, between, mid, above = model.band_floors
    assert between == low and above == mid and 0 < low < mid


def test_the_step_is_the_tallest_rise_between_neighbouring_cells() -> None:
    grid = np.zeros((5, 4), dtype=np.float32)
    assert course_step(grid) == 0.0
    grid[2, 1] = 0.07  # one block: a rise of 0.07 at each of its edges
    grid[4, 3] = -0.02  # a dip at a corner is a step of 0.02
    assert course_step(grid) == pytest.approx(0.07)
    grid[:, 2] = 0.12  # a long block across the course: rises along y
    assert course_step(grid) == pytest.approx(0.14)  # 0.12 next to the dip's -0.02
    assert course_step(np.zeros((1, 1))) == 0.0  # one cell has no neighbours


def test_the_model_round_trips_through_json_and_refuses_bad_entries() -> None:
    model = UncertaintyModel(1.5, 0.3, 8, 96, 0.7, 0.94, step_scale=10.0)
    assert UncertaintyModel.from_json(model.to_json(), "here") == model
    assert model.std(0.4, 0.05) == pytest.approx(np.sqrt(0.6**2 + 0.3**2 + 0.5**2))
    # A model recorded before the step term reads back as one without it.
    older = {k: v for k, v in model.to_json().items() if k != "step_scale"}
    assert UncertaintyModel.from_json(older, "here").step_scale == 0.0
    assert UncertaintyModel.from_json(older, "here").std(0.4, 0.05) == pytest.approx(
        np.hypot(0.6, 0.3)
    )
    banded = UncertaintyModel(1.5, 0.0, 8, 96, 0.7, 0.94, 0.0, (0.03, 0.1), (0.2, 0.5, 1.0))
    assert UncertaintyModel.from_json(banded.to_json(), "here") == banded
    assert banded.std(0.4, 0.05) == pytest.approx(np.hypot(0.6, 0.5))
    assert "0.2 below 3 cm, 0.5 to 10 cm, 1 above" in banded.formula()
    # A model from before the bands reads back without them.
    unbanded = {k: v for k, v in model.to_json().items() if not k.startswith("band_")}
    assert UncertaintyModel.from_json(unbanded, "here") == model
    # So does one from before the coverage fit: its floors were fitted by likelihood.
    covered = replace(banded, fit=CalibrationFit.coverage)
    assert UncertaintyModel.from_json(covered.to_json(), "here") == covered
    assert covered.formula().endswith("(floors for 68.3 % coverage)")
    older_fit = {k: v for k, v in covered.to_json().items() if k != "fit"}
    assert UncertaintyModel.from_json(older_fit, "here").fit == CalibrationFit.likelihood
    for bad in (
        {**banded.to_json(), "band_edges": [0.1, 0.03]},
        {**banded.to_json(), "band_floors": [0.2, 0.5]},
        {**banded.to_json(), "band_floors": [0.2, "0.5", 1.0]},
        {**banded.to_json(), "band_edges": 0.03},
        {**model.to_json(), "scale": -1},
        {**model.to_json(), "floor": float("nan")},
        {**model.to_json(), "step_scale": "10"},
        {**model.to_json(), "courses": "8"},
        {**model.to_json(), "fit": "gaussian"},
        {**model.to_json(), "fit": ["coverage"]},
        "scale",
    ):
        with pytest.raises(UsageError, match="uncertainty"):
            UncertaintyModel.from_json(bad, "here")


def test_calibration_draws_a_seeded_subset_of_a_large_space_and_all_of_a_small_one() -> None:
    valid = [
        str(d)
        for d in make_design_space(
            load_config(["design_space=wheel_leg_asymmetric"])
        ).valid_designs()
    ]
    assert len(valid) == 1296
    assert calibration_draw(valid, 0, 7) == valid
    assert calibration_draw(valid[:12], 144, 7) == valid[:12]
    drawn = calibration_draw(valid, 144, 7)
    assert len(drawn) == len(set(drawn)) == 144 and set(drawn) <= set(valid)
    assert drawn == sorted(drawn, key=valid.index)
    assert calibration_draw(valid, 144, 7) == drawn  # a resumed run draws the same
    assert calibration_draw(valid, 144, 8) != drawn  # each course its own draw


def test_terminal_estimates_are_the_heads_mean_and_spread() -> None:
    config = load_config([])
    space = make_design_space(config)
    torch.manual_seed(0)
    network = QNetwork((50, 20), space.state_size, space.n_modules, (4,), 3, (16,), heads=4)
    grid = np.random.default_rng(0).uniform(0, 0.1, (50, 20)).astype(np.float32)
    both = terminal_estimates(network, space, grid)
    assert len(both) == len(space.all_designs())
    assert all(spread > 0 for _, spread in both.values())
    single = QNetwork((50, 20), space.state_size, space.n_modules, (4,), 3, (16,))
    assert all(spread == 0 for _, spread in terminal_estimates(single, space, grid).values())


def test_verify_takes_the_highest_upper_bounds() -> None:
    candidates = [
        Candidate("lll", 5.0, 0.1),
        Candidate("wll", 4.6, 1.0),  # lower estimate, far less certain: bound 5.6
        Candidate("www", 4.9, 0.0),
        Candidate("lwl", 3.0, None),
    ]
    assert [c.design for c in most_hopeful(candidates, 2)] == ["wll", "lll"]
    assert [c.design for c in most_hopeful(candidates, 4)][-1] == "lwl"
