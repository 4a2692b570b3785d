"""The uncertainty model: its fit, its coverage, its record in a checkpoint, and which
designs ``select verify`` simulates. Plain numpy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from designrl.config.loading import load_config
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
    for bad in (
        {**model.to_json(), "scale": -1},
        {**model.to_json(), "floor": float("nan")},
        {**model.to_json(), "step_scale": "10"},
        {**model.to_json(), "courses": "8"},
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
