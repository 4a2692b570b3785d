"""The learned controller in PyBullet: an untrained policy is the scripted gait exactly, a
trained one acts on what it senses, a policy is named by its file in the cache key, a
plug-in drives through the config, and evolution runs, checkpoints and resumes exactly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from designrl.config.loading import load_config
from designrl.config.schema import AppConfig
from designrl.errors import UsageError
from designrl.rl.controller_training import ControllerTrainer
from designrl.rl.episodes import LocalPool, RolloutWorker
from designrl.sim.cache import simulator_key
from designrl.sim.control import BodyState, ScriptedController
from designrl.sim.factory import SimulatorSettings, make_design_space, make_simulator
from designrl.sim.modular_policy import SCALED_GAIT, ModularPolicy, PolicyShape
from designrl.sim.policy_file import PolicyFile, write_policy
from designrl.sim.robot import describe_robot
from designrl.sim.terrain import make_height_map

SHORT = ["sim.control_steps=40", "sim.settle_steps=5"]
TINY_ES = [
    *SHORT,
    "logger=none",
    "es.population=2",
    "es.pairs=2",
    "es.designs=[lwl,www]",
    "es.eval_courses=1",
    "es.eval_trials=1",
    "es.eval_interval=2",
]


def _policy(config: AppConfig, parameters: np.ndarray, hidden: int = 0) -> ModularPolicy:
    return ModularPolicy(
        config.controller, config.robot.leg, config.robot.wheel, PolicyShape(hidden), parameters
    )


@pytest.mark.parametrize("hidden", [0, 6])
def test_an_untrained_policy_drives_exactly_as_the_scripted_gait(hidden: int) -> None:
    config = load_config([*SHORT, "terrain=high", "terrain.seed=3"])
    space = make_design_space(config)
    height_map = make_height_map(config.terrain)
    with make_simulator(config, space) as simulator:
        for design in ("lwl", "www", "lnl"):
            simulator.controller = ScriptedController(
                config.controller, config.robot.leg, config.robot.wheel
            )
            scripted = simulator.simulate(space.parse(design), height_map, 2, 5).distances
            simulator.controller = _policy(config, PolicyShape(hidden).initial(0), hidden)
            learned = simulator.simulate(space.parse(design), height_map, 2, 5).distances
            assert learned == scripted  # bit for bit


def test_the_policy_drives_wheel_legs_with_no_parameters_of_their_own() -> None:
    """A wheel-leg's wheel takes the wheel's reflexes and its joints the gait: an untrained
    policy is still the scripted gait, and a trained one of the same size drives it."""
    config = load_config(
        [*SHORT, "terrain=high", "terrain.seed=3", "design_space=wheel_leg_symmetric"]
    )
    space = make_design_space(config)
    height_map = make_height_map(config.terrain)
    trained = _policy(config, np.random.default_rng(0).normal(0, 0.5, PolicyShape().size))
    with make_simulator(config, space) as simulator:
        for design in ("hhh", "lhw", "hnl"):
            simulator.controller = ScriptedController(
                config.controller, config.robot.leg, config.robot.wheel
            )
            scripted = simulator.simulate(space.parse(design), height_map, 2, 5).distances
            simulator.controller = _policy(config, PolicyShape().initial(0))
            assert simulator.simulate(space.parse(design), height_map, 2, 5).distances == scripted
            simulator.controller = trained
            assert simulator.simulate(space.parse(design), height_map, 2, 5).distances != scripted


def test_a_trained_policy_acts_on_what_it_senses() -> None:
    config = load_config([*SHORT, "terrain=high", "terrain.seed=3"])
    space = make_design_space(config)
    parameters = np.random.default_rng(0).normal(0, 0.5, PolicyShape().size)
    policy = _policy(config, parameters)
    height_map = make_height_map(config.terrain)
    with make_simulator(config, space) as simulator:
        simulator.controller = policy
        moved = simulator.simulate(space.parse("lwl"), height_map, 1, 5).distances
        simulator.controller = ScriptedController(
            config.controller, config.robot.leg, config.robot.wheel
        )
        scripted = simulator.simulate(space.parse("lwl"), height_map, 1, 5).distances
    assert moved != scripted
    # Its reflexes act on sensing only: without sensors (outside a simulation), a policy
    # whose gait scales are 0 commands exactly the gait.
    reflexes_only = parameters.copy()
    reflexes_only[-len(SCALED_GAIT) :] = 0.0
    policy = _policy(config, reflexes_only)
    gait = ScriptedController(config.controller, config.robot.leg, config.robot.wheel)
    modules = describe_robot(space.parse("lwl"), space, config.robot).modules
    policy.reset(modules)
    gait.reset(modules)
    state = BodyState(0.3, 0.1, 0.0, 0.05)
    assert policy.act(state) == gait.act(state)


def test_a_learned_controller_is_named_in_the_cache_key_by_its_file(tmp_path: Path) -> None:
    config = load_config([])
    shape = PolicyShape()
    path = tmp_path / "policy.json"
    write_policy(PolicyFile(shape, shape.initial(0), config.controller, {}), path)
    learned = load_config(["controller=learned", f"controller.checkpoint={path}"])
    before = simulator_key(learned)
    assert before != simulator_key(config)  # even a policy equal to the gait: another file
    write_policy(PolicyFile(shape, shape.initial(0) + 0.01, config.controller, {}), path)
    assert simulator_key(learned) != before


def test_a_plug_in_controller_drives_through_the_config() -> None:
    config = load_config(
        [
            *SHORT,
            "controller.name=still",
            "controller.factory=tests.plugins.still_controller:make_still",
            "+controller.options.crouch=0.05",
            "terrain=low",
        ]
    )
    space = make_design_space(config)
    with make_simulator(config, space) as simulator:
        assert type(simulator.controller).__name__ == "StandStill"
        distances = simulator.simulate(space.parse("lwl"), make_height_map(config.terrain), 2, 1)
    assert max(abs(d) for d in distances.distances) < 0.1  # it stands still
    scripted = load_config([*SHORT, "terrain=low"])
    assert simulator_key(config) != simulator_key(scripted)
    # The docs page includes this very file (a formatter once broke the include line).
    page = (Path(__file__).parents[2] / "docs" / "controllers.md").read_text()
    assert '--8<-- "tests/plugins/still_controller.py"' in page


def _trainer(tmp_path: Path, generations: int, name: str = "run") -> ControllerTrainer:
    config = load_config([*TINY_ES, f"es.generations={generations}"])
    space = make_design_space(config)
    return ControllerTrainer(config, LocalPool(config), space, tmp_path / name / "c.json")


def test_evolution_runs_writes_a_drivable_policy_and_resumes_bit_for_bit(tmp_path: Path) -> None:
    straight = _trainer(tmp_path, 3, "straight")
    summary = straight.run()
    # 5 members on 2 pairs a generation; the 2 designs on 1 course at the start, at
    # generation 2 and at the end.
    assert summary.generations == 3 and summary.trials == 3 * 5 * 2 + 3 * 2
    assert set(summary.last_eval) == {
        "eval/distance/lwl",
        "eval/distance/www",
        "eval/mean_distance",
    }
    assert not np.allclose(straight.state.parameters, 0.0)  # it moved off the gait
    policy = load_config(["controller=learned", f"controller.checkpoint={summary.policy}"])
    with make_simulator(policy, make_design_space(policy)) as simulator:
        assert isinstance(simulator.controller, ModularPolicy)

    first = _trainer(tmp_path, 1, "broken")
    first.run()
    resumed = _trainer(tmp_path, 3, "resumed")
    resumed.load(first.checkpoint_path)
    resumed.run()
    np.testing.assert_array_equal(resumed.state.parameters, straight.state.parameters)
    np.testing.assert_array_equal(resumed.state.second_moment, straight.state.second_moment)
    # The broken run's last evaluation (at its end, generation 1) is the only extra.
    assert resumed.trials == straight.trials + 2


def test_a_resume_is_refused_for_other_settings_or_files(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path, 1)
    trainer.run()
    other = load_config([*TINY_ES, "es.sigma=0.1"])
    stranger = ControllerTrainer(
        other, LocalPool(other), make_design_space(other), tmp_path / "o.json"
    )
    with pytest.raises(UsageError, match=r"es.sigma=0.05; this run has es.sigma=0.1"):
        stranger.load(trainer.checkpoint_path)
    bad = tmp_path / "bad.json"
    for content, message in (
        ("not json", "not JSON"),
        (json.dumps({"format": "x"}), "not a controller checkpoint"),
    ):
        bad.write_text(content)
        with pytest.raises(UsageError, match=message):
            _trainer(tmp_path, 2).load(bad)
    state = json.loads(trainer.checkpoint_path.read_text())
    bad.write_text(json.dumps({**state, "parameters": state["parameters"][:3]}))
    with pytest.raises(UsageError, match="parameters: must be 73 finite numbers"):
        _trainer(tmp_path, 2).load(bad)
    with pytest.raises(UsageError, match=r"es.designs: 'xyz' is not a valid design"):
        config = load_config([*TINY_ES, "es.designs=[xyz]"])
        ControllerTrainer(config, LocalPool(config), make_design_space(config), bad)


def test_the_policy_travels_to_the_actors_with_their_settings(tmp_path: Path) -> None:
    """An actor on another node may not have the file: the settings carry the policy."""
    shape = PolicyShape()
    path = tmp_path / "policy.json"
    parameters = shape.initial(0) + 0.02
    write_policy(PolicyFile(shape, parameters, load_config([]).controller, {}), path)
    settings = SimulatorSettings.of(
        load_config([*SHORT, "controller=learned", f"controller.checkpoint={path}"])
    )
    path.unlink()
    worker = RolloutWorker(settings)
    try:
        assert isinstance(worker.simulator.controller, ModularPolicy)
        np.testing.assert_array_equal(worker.simulator.controller._blocks["gait_scales"][0], 0.02)
    finally:
        worker.close()


def test_the_scripted_gaits_cache_key_is_what_it_was() -> None:
    """Every stored ground truth is keyed by this: a change that moves it must be meant
    (bump SIMULATION_REVISION and update the pin), never a side effect of a refactor."""
    assert simulator_key(load_config([])) == "4a924ee7648d28f9d219accb5a8284f1"


@pytest.mark.parametrize(
    ("factory", "message"),
    [
        (
            "tests.plugins.broken_controller:make",
            "cannot import tests.plugins.broken_controller: RuntimeError: no robot here",
        ),
        (".relative:make", "cannot import .relative: TypeError"),
        ("os:getcwd", "failed: TypeError"),
        ("tests.plugins.still_controller:ScriptedController", "is for a plug-in"),
        (
            "builtins:slice",
            "returned a slice, not a Controller (no reset, nominal, standing_height, act)",
        ),
    ],
)
def test_a_broken_plug_in_is_refused_in_one_line_before_any_actor_starts(
    factory: str, message: str
) -> None:
    name = "scripted" if "ScriptedController" in factory else "mine"
    config = load_config([f"controller.name={name}", f"controller.factory={factory}"])
    with pytest.raises(UsageError) as error:
        SimulatorSettings.of(config)  # what every rollout pool is built from
    assert message in str(error.value) and "\n" not in str(error.value)


def test_a_policy_path_of_an_unknown_user_is_refused_in_one_line() -> None:
    config = load_config(["controller=learned", "controller.checkpoint='~nosuchuser12/p.json'"])
    with pytest.raises(UsageError, match=r"controller.checkpoint='~nosuchuser12/p.json'"):
        SimulatorSettings.of(config)


def test_the_shipped_policy_drives_with_no_checkpoint_and_says_where_it_came_from() -> None:
    from designrl.sim.controllers import SHIPPED_POLICY
    from designrl.sim.policy_file import read_policy

    shipped = read_policy(SHIPPED_POLICY)
    assert shipped.provenance["generations"] == 300 and shipped.provenance["run_id"]
    assert shipped.provenance["train_command"].startswith("designrl train-controller")
    assert len(shipped.parameters) == shipped.shape.size  # linear reflexes: 73
    config = load_config([*SHORT, "controller=learned", "terrain=low"])
    space = make_design_space(config)
    with make_simulator(config, space) as simulator:
        assert type(simulator.controller).__name__ == "ModularPolicy"
        result = simulator.simulate(space.parse("lwl"), make_height_map(config.terrain), 1, 0)
    assert result.mean > 0


def test_without_a_shipped_policy_the_refusal_says_how_to_get_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from designrl.sim import controllers

    monkeypatch.setattr(controllers, "SHIPPED_POLICY", tmp_path / "absent.json")
    with pytest.raises(UsageError, match="designrl train-controller"):
        SimulatorSettings.of(load_config(["controller=learned"]))
