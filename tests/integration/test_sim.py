from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from designrl.config.loading import load_config
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.modular_policy import ModularPolicy, PolicyShape
from designrl.sim.simulator import FAIL_FLIPPED, FAIL_LAUNCHED, FAIL_OFF_COURSE, Simulator
from designrl.sim.terrain import HeightMap, generate_height_map

VALID = "lll llw lwl lww wll wlw wwl www lnl lnw wnl wnw".split()


def _flat(length: float = 16.0, width: float = 4.0) -> HeightMap:
    cells = (round(length / 0.05), round(width / 0.05))
    return HeightMap(np.zeros(cells, dtype=np.float32), 0.05, (-1.0, -width / 2))


@pytest.fixture(scope="module")
def short_simulator() -> Simulator:
    config = load_config(["sim.control_steps=36"])
    simulator = make_simulator(config, make_design_space(config))
    yield simulator
    simulator.close()


@pytest.mark.parametrize("design_text", VALID)
def test_every_valid_design_moves_forward_on_flat(
    short_simulator: Simulator, design_text: str
) -> None:
    design = short_simulator.space.parse(design_text)
    result = short_simulator.simulate(design, _flat(), trials=2, seed=0)
    assert result.design == design_text
    assert len(result.trials) == 2
    assert all(math.isfinite(d) for d in result.distances)
    assert not any(result.failed)
    # 36 control steps = 3 s: every design makes headway along +x.
    assert result.min > 0.2, result.distances
    assert result.min <= result.mean <= result.max


def test_results_are_deterministic_in_the_seed(short_simulator: Simulator) -> None:
    design = short_simulator.space.parse("lwl")
    terrain = generate_height_map(load_config(["terrain=mid"]).terrain)
    first = short_simulator.simulate(design, terrain, 2, seed=7)
    short_simulator.simulate(short_simulator.space.parse("www"), _flat(), 1, seed=0)
    again = short_simulator.simulate(design, terrain, 2, seed=7)
    short_simulator.simulate(short_simulator.space.parse("lnl"), terrain, 1, seed=0)
    assert short_simulator.simulate(design, terrain, 2, seed=7).distances == first.distances
    assert short_simulator.simulate(design, terrain, 2, seed=7).distances == first.distances
    other = short_simulator.simulate(design, terrain, 2, seed=8)
    assert first.distances == again.distances
    assert first.distances != other.distances
    # Trials within one evaluation start from different perturbations.
    assert first.distances[0] != first.distances[1]


def test_a_result_does_not_depend_on_what_the_simulator_ran_before() -> None:
    """Two evolved policies on one course, found by train-controller: before the robot was
    loaded afresh for every call, the second went 5.84 m after the first and 5.27 m in a
    fresh world, so Ray workers with other histories evolved other policies from one seed."""
    pair = json.loads((Path(__file__).parent.parent / "data" / "history_pair.json").read_text())
    config = load_config(
        [f"terrain={pair['terrain']['name']}", f"terrain.seed={pair['terrain']['seed']}"]
    )
    space = make_design_space(config)
    design, course = space.parse(pair["design"]), generate_height_map(config.terrain)

    def policy(name: str) -> ModularPolicy:
        leg, wheel = config.robot.leg, config.robot.wheel
        return ModularPolicy(config.controller, leg, wheel, PolicyShape(0), np.array(pair[name]))

    with make_simulator(config, space) as simulator:
        simulator.controller = policy("after")
        fresh = simulator.simulate(design, course, 1, pair["trial_seed"]).distances
    with make_simulator(config, space) as simulator:
        simulator.controller = policy("before")
        simulator.simulate(design, course, 1, pair["trial_seed"])
        simulator.controller = policy("after")
        after = simulator.simulate(design, course, 1, pair["trial_seed"]).distances
    assert after == fresh


def test_terrain_and_robot_are_reused_until_they_change(short_simulator: Simulator) -> None:
    terrain = generate_height_map(load_config(["terrain=low"]).terrain)
    short_simulator.set_terrain(terrain)
    builds = short_simulator.terrain_builds
    short_simulator.set_terrain(generate_height_map(load_config(["terrain=low"]).terrain))
    short_simulator.simulate(short_simulator.space.parse("lll"), terrain, 1, seed=0)
    assert short_simulator.terrain_builds == builds
    short_simulator.set_terrain(generate_height_map(load_config(["terrain=high"]).terrain))
    assert short_simulator.terrain_builds == builds + 1
    robot = short_simulator.load_robot(short_simulator.space.parse("lll"))
    assert short_simulator.load_robot(short_simulator.space.parse("lll")) is robot
    assert short_simulator.load_robot(short_simulator.space.parse("www")) is not robot


def test_terrain_collision_matches_the_height_map(short_simulator: Simulator) -> None:
    terrain = generate_height_map(load_config(["terrain=high", "terrain.seed=2"]).terrain)
    short_simulator.set_terrain(terrain)
    rng = np.random.default_rng(0)
    ii = rng.integers(0, terrain.shape[0], 500)
    jj = rng.integers(0, terrain.shape[1], 500)
    xs = terrain.origin[0] + (ii + 0.5) * terrain.cell_size
    ys = terrain.origin[1] + (jj + 0.5) * terrain.cell_size
    hits = short_simulator.client.rayTestBatch(
        [(x, y, 1.0) for x, y in zip(xs, ys, strict=True)],
        [(x, y, -1.0) for x, y in zip(xs, ys, strict=True)],
    )
    ground = set(short_simulator.terrain_bodies)
    errors = [
        abs(h[3][2] - terrain.heights[i, j])
        for h, i, j in zip(hits, ii, jj, strict=True)
        if h[0] in ground
    ]
    assert len(errors) > 450
    assert max(errors) < 1e-4


def test_leaving_the_side_of_the_course_fails_the_trial() -> None:
    # A controller told to steer away from the x-axis on a 1 m wide course drives off it.
    config = load_config(["controller.lateral_gain=-20", "controller.max_heading=1.5"])
    with make_simulator(config, make_design_space(config)) as simulator:
        result = simulator.simulate(simulator.space.parse("www"), _flat(width=1.0), 2, seed=1)
    assert result.failed == [True, True]
    assert {t.failure for t in result.trials} == {FAIL_OFF_COURSE}
    assert all(math.isfinite(d) for d in result.distances)


def test_a_flipped_body_fails_the_trial() -> None:
    # flip_cos above 1 makes any attitude count as flipped: the check runs every step.
    config = load_config(["sim.flip_cos=1.5"])
    with make_simulator(config, make_design_space(config)) as simulator:
        result = simulator.simulate(simulator.space.parse("lll"), _flat(), 1, seed=0)
    assert result.trials[0].failure == FAIL_FLIPPED
    assert math.isfinite(result.trials[0].distance)


# Stiff position control with one physics step per control step blows the simulation up.
UNSTABLE = ["sim.position_gain=100", "sim.velocity_gain=0", "sim.physics_substeps=1"]


def test_a_blown_up_simulation_scores_finite_failed_trials() -> None:
    config = load_config([*UNSTABLE, "sim.control_steps=40"])
    with make_simulator(config, make_design_space(config)) as simulator:
        results = [simulator.simulate(simulator.space.parse(d), _flat(), 3, seed=0) for d in VALID]
    trials = [t for r in results for t in r.trials]
    assert all(math.isfinite(t.distance) and abs(t.distance) < 20 for t in trials)
    assert all(math.isfinite(r.mean) for r in results)
    assert sum(t.failure is not None for t in trials) > len(trials) // 2


def test_a_body_moving_faster_than_max_speed_fails_as_launched() -> None:
    # Any real motion exceeds 1 mm/s: the check runs on every control step.
    config = load_config(["sim.max_speed=0.001", "sim.control_steps=20"])
    with make_simulator(config, make_design_space(config)) as simulator:
        result = simulator.simulate(simulator.space.parse("www"), _flat(), 1, seed=0)
    assert result.trials[0].failure == FAIL_LAUNCHED
    assert math.isfinite(result.trials[0].distance)


def test_failed_trials_are_retried_from_new_starts_with_on_failure_retry() -> None:
    config = load_config(
        ["sim.flip_cos=1.5", "sim.on_failure=retry", "sim.failure_retries=2", "sim.control_steps=5"]
    )
    with make_simulator(config, make_design_space(config)) as simulator:
        result = simulator.simulate(simulator.space.parse("lll"), _flat(), 2, seed=0)
    # Every attempt fails (any attitude is "flipped"), so each trial used all three.
    assert [t.attempts for t in result.trials] == [3, 3]
    assert result.failed == [True, True]
    config = load_config(["sim.on_failure=score", "sim.flip_cos=1.5", "sim.control_steps=5"])
    with make_simulator(config, make_design_space(config)) as simulator:
        scored = simulator.simulate(simulator.space.parse("lll"), _flat(), 2, seed=0)
    assert [t.attempts for t in scored.trials] == [1, 1]


def test_a_retried_trial_that_succeeds_is_not_failed(short_simulator: Simulator) -> None:
    config = load_config(["sim.on_failure=retry", "sim.control_steps=36"])
    with make_simulator(config, make_design_space(config)) as simulator:
        retried = simulator.simulate(simulator.space.parse("wnw"), _flat(), 2, seed=3)
    plain = short_simulator.simulate(short_simulator.space.parse("wnw"), _flat(), 2, seed=3)
    # Nothing fails on flat ground: the retry policy changes nothing.
    assert retried.distances == plain.distances and not any(retried.failed)


def test_bad_failure_policies_are_refused() -> None:
    for override, message in (
        ("sim.on_failure=ignore", "sim.on_failure='ignore': allowed: score, retry"),
        ("sim.failure_retries=-1", "sim.failure_retries=-1: must be between 0 and 100"),
    ):
        with pytest.raises(ValueError, match=None) as caught:
            config = load_config([override])
            make_simulator(config, make_design_space(config))
        assert message in str(caught.value)


def test_bad_trial_counts_are_refused(short_simulator: Simulator) -> None:
    with pytest.raises(ValueError, match="trials=0"):
        short_simulator.simulate(short_simulator.space.parse("lll"), _flat(), 0, 0)


def test_a_dense_map_is_one_terrain_body_whose_surface_is_every_cell(
    short_simulator: Simulator,
) -> None:
    # A measured map has a box per cell: far past the 16 shapes one PyBullet shape array
    # holds. All of them sit on one body, and rays find every cell's own height.
    rng = np.random.default_rng(3)
    heights = rng.uniform(0.0, 0.04, size=(120, 40)).astype(np.float32)
    dense = HeightMap(heights, 0.05, (-1.0, -1.0))
    short_simulator.set_terrain(dense)
    _floor, *terrain = short_simulator.terrain_bodies
    assert len(terrain) == 1
    assert short_simulator.client.getNumJoints(terrain[0]) == 0
    ii, jj = np.meshgrid(np.arange(120), np.arange(40), indexing="ij")
    xs = -1.0 + (ii.ravel() + 0.5) * 0.05
    ys = -1.0 + (jj.ravel() + 0.5) * 0.05
    hits = short_simulator.client.rayTestBatch(
        [(x, y, 1.0) for x, y in zip(xs, ys, strict=True)],
        [(x, y, -1.0) for x, y in zip(xs, ys, strict=True)],
    )
    found = np.array([h[3][2] for h in hits])
    assert all(h[0] == terrain[0] for h in hits)
    assert np.max(np.abs(found - heights.ravel())) < 1e-4
    # A second map written to the same file is built as itself, not as the first.
    short_simulator.set_terrain(HeightMap(heights[::-1].copy(), 0.05, (-1.0, -1.0)))
    again = short_simulator.client.rayTestBatch([(xs[0], ys[0], 1.0)], [(xs[0], ys[0], -1.0)])
    assert abs(again[0][3][2] - heights[-1, 0]) < 1e-4


def test_a_robot_starts_on_the_ground_under_it_when_the_map_dips_below_the_start(
    short_simulator: Simulator,
) -> None:
    # A measured map's lowest point (here a 30 cm pit 8 m ahead) is its floor; the robot
    # still starts standing on the ground at the start, not inside it.
    heights = np.zeros((320, 80), dtype=np.float32)
    heights[180:200, :] = -0.3
    pitted = HeightMap(heights, 0.05, (-1.0, -2.0))
    flat = short_simulator.simulate(short_simulator.space.parse("www"), _flat(), 2, seed=4)
    result = short_simulator.simulate(short_simulator.space.parse("www"), pitted, 2, seed=4)
    assert not any(result.failed)
    # 36 steps never reach the pit: the same drive as on a flat floor.
    assert result.distances == pytest.approx(flat.distances, abs=0.05)
    # The pit spans x 8-9 m: its rim is within a leg's reach (0.5 m) of 8.3, not of 8.5.
    assert short_simulator._ground_near(0.0, 0.0) == 0.0
    assert short_simulator._ground_near(8.3, 0.0) == 0.0
    assert short_simulator._ground_near(8.5, 0.0) == pytest.approx(-0.3)


def test_the_machine_speed_is_a_trial_and_its_bare_replay_of_one_fixed_design() -> None:
    from designrl.config.loading import load_config
    from designrl.sim.speed import measure_machine_speed

    # Whatever space and course the run uses: the workload is the paper's lll on mid seed 0.
    speed = measure_machine_speed(
        load_config(["sim.control_steps=20", "design_space=wheel_leg_asymmetric"]), repeats=2
    )
    assert speed.repeats == 2
    # Bare PyBullet is the same physics without the controller: never much slower.
    assert 0 < speed.bare_pybullet_s < 1.5 * speed.trial_s < 5


def test_bench_sim_times_both_collision_modes_on_a_generated_course_against_bare_pybullet() -> None:
    from designrl.apps.bench.simulator import SIM_DESIGNS, bench_sim

    figures = bench_sim(load_config(["sim.control_steps=20", "terrain=high"]), repeats=1)
    assert figures["designs"] == list(SIM_DESIGNS) and figures["trials_per_design"] == 1
    assert figures["terrain"] == "high seed 0"
    boxes, heightfield = figures["collision"]["boxes"], figures["collision"]["heightfield"]
    assert figures["trial_s_median"] == boxes["trial_s_median"] > 0
    for mode in (boxes, heightfield):
        # The replay is the same physics without the controller: never much slower, and the
        # controller and bookkeeping cost a fraction of the stepping, not a multiple.
        assert 0 < mode["bare_s_median"] < 1.5 * mode["trial_s_median"]
        assert 0.5 < mode["overhead_ratio"] < 3 and mode["terrain_build_s"] > 0
    # Boxes are the blocks exactly; a heightfield slopes between cells at a block's edge.
    assert boxes["edge_error_m"] < 1e-3 < heightfield["edge_error_m"]
