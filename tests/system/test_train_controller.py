"""``designrl train-controller`` end to end: real Ray actors, real PyBullet, a real SQLite
MLflow store; the policy it writes drives ``simulate``, and a network trained on another
controller's distances is refused by ``select``."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from designrl.sim.policy_file import read_policy
from tests.conftest import REPO
from tests.system.servers import call, clean_env, explorer, run_designrl, select

TINY = [
    "sim.control_steps=40",
    "sim.settle_steps=5",
    "es.population=2",
    "es.pairs=2",
    "es.designs=[lwl,www]",
    "es.eval_courses=1",
    "es.eval_trials=1",
    "es.eval_interval=2",
    "ray.num_actors=2",
]


def _client(cwd: Path):  # type: ignore[no-untyped-def]
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=f"sqlite:///{cwd / 'mlflow.db'}")


@pytest.fixture(scope="module")
def evolved(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, Path]:
    """Two generations, then the same run resumed from its checkpoint to three."""
    cwd = tmp_path_factory.mktemp("controller")
    first = run_designrl(cwd, "train-controller", *TINY, "es.generations=2")
    assert first.returncode == 0, first.stderr[-3000:]
    run_id = first.stdout.split("MLflow run: ")[1].split()[0]
    checkpoint = Path(first.stdout.split("checkpoint: ")[1].split()[0])
    second = run_designrl(
        cwd, "train-controller", *TINY, "es.generations=3", f"resume={checkpoint}"
    )
    assert second.returncode == 0, second.stderr[-3000:]
    assert f"MLflow run: {run_id}" in second.stdout
    return cwd, run_id, checkpoint.with_name("policy.json")


def test_the_run_logs_fitness_and_evaluations_once_per_generation(
    evolved: tuple[Path, str, Path],
) -> None:
    cwd, run_id, policy = evolved
    client = _client(cwd)
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED" and run.data.tags["kind"] == "controller"
    for key in ("fitness/mean", "fitness/max", "fitness/mean_policy", "es/trials_per_s"):
        assert [m.step for m in client.get_metric_history(run_id, key)] == [1, 2, 3], key
    steps = [m.step for m in client.get_metric_history(run_id, "eval/distance/lwl")]
    assert steps == [0, 2, 3]  # the scripted gait first, then every 2nd and the last
    logged = {a.path for a in client.list_artifacts(run_id, "controller")}
    assert logged == {
        "controller/policy.json",
        "controller/controller_checkpoint.json",
        "controller/training_curve.png",
    }
    # The curve covers the resumed run's three generations, beside the policy.
    assert (policy.parent / "training_curve.png").stat().st_size > 10_000


def test_a_straight_run_evolves_the_stopped_and_resumed_runs_policy(
    evolved: tuple[Path, str, Path], tmp_path: Path
) -> None:
    """Deterministic from the seed on Ray: other actors, other timing, no stop, same policy."""
    straight = run_designrl(tmp_path, "train-controller", *TINY, "es.generations=3", "logger=none")
    assert straight.returncode == 0, straight.stderr[-3000:]
    policy = Path(straight.stdout.split("policy: ")[1].split()[0])
    assert read_policy(policy).parameters.tolist() == read_policy(evolved[2]).parameters.tolist()


def test_the_policy_drives_simulate_and_is_refused_by_a_scripted_network(
    evolved: tuple[Path, str, Path],
) -> None:
    cwd, _, policy = evolved
    learned = ["controller=learned", f"controller.checkpoint={policy}"]
    simulated = run_designrl(cwd, "simulate", "design=lwl", "terrain=high", *learned)
    assert simulated.returncode == 0, simulated.stderr
    assert "mean " in simulated.stdout
    refused = run_designrl(cwd, "select", "terrain=high", *learned)
    assert refused.returncode == 2
    assert refused.stderr.count("\n") == 1 and "Traceback" not in refused.stderr
    assert "trained with controller scripted; this config drives with learned" in refused.stderr


def test_a_plug_in_controller_runs_from_the_command_line(tmp_path: Path) -> None:
    env = clean_env(PYTHONPATH=str(REPO))
    result = run_designrl(
        tmp_path,
        "simulate",
        "design=lwl",
        "controller.name=still",
        "controller.factory=tests.plugins.still_controller:make_still",
        "output=json",
        env=env,
    )
    assert result.returncode == 0, result.stderr
    assert '"mean"' in result.stdout


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("es.designs=[xyz]", "es.designs: 'xyz' is not a valid design"),
        ("resume=missing.json", "resume='missing.json': no such controller checkpoint"),
        ("controller=learned", "train-controller evolves the scripted gait's reflexes"),
        ("es.population=0", "es.population=0"),
    ],
)
def test_bad_input_is_one_line_and_leaves_nothing(
    tmp_path: Path, override: str, message: str
) -> None:
    result: subprocess.CompletedProcess[str] = run_designrl(
        tmp_path, "train-controller", "logger=none", override
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and message in result.stderr, result.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.long
def test_bench_controller_tables_both_controllers_per_design(
    evolved: tuple[Path, str, Path],
) -> None:
    cwd, _, policy = evolved
    result = run_designrl(
        cwd,
        "bench",
        "controller",
        f"controller.checkpoint={policy}",
        "evaluation.terrains_per_class=1",
        "evaluation.truth_trials=1",
        "sim.control_steps=40",
        "evaluation.output_dir=bench",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    figures = json.loads(result.stdout)
    assert set(figures["table"]) == {"low", "mid", "high"}
    row = figures["table"]["high"]["lwl"]
    assert set(row) == {"scripted", "learned", "ratio"}
    assert set(row["learned"]) == {"mean", "spread", "flipped", "off_course", "reached_end"}
    assert figures["course_end_m"] == 15.0  # the 16 m course from x = -1
    assert 0 <= figures["reached_end"]["learned"]["low"] <= 1
    assert len(figures["per_design_ratio"]) == 12
    for terrain_class in ("low", "mid", "high"):
        change = figures["ranking_change"][terrain_class]
        assert -1 <= change["learned_vs_scripted"]["spearman"] <= 1
        assert 0 <= change["noise_floor"]["top1_agreement"] <= 1
    # 3 classes x 12 designs: the scripted gait with two seed sets, the learned one with one.
    assert figures["simulated"]["scripted"]["simulated"] == 72
    assert figures["simulated"]["learned"]["simulated"] == 36
    assert (cwd / "bench" / "controller_comparison.png").stat().st_size > 10_000
    assert figures["policy"]["sha256"] == read_policy(policy).sha256


@pytest.mark.long
def test_a_network_trained_on_the_learned_controller_selects_ranks_evaluates_and_explores(
    evolved: tuple[Path, str, Path],
) -> None:
    """Every command that simulates or selects takes ``controller=learned``, and a network
    trained on its distances is refused where another controller drives."""
    cwd, _, policy = evolved
    learned = ["controller=learned", f"controller.checkpoint={policy}"]
    trained = run_designrl(
        cwd, "train", "experiment=quick", "train.episodes=20", "train.eval_terrains=0", *learned
    )
    assert trained.returncode == 0, trained.stderr[-3000:]
    run_id = trained.stdout.split("MLflow run: ")[1].split()[0]
    network = [f"checkpoint={run_id}", *learned]
    selected = run_designrl(cwd, "select", "terrain=high", "output=json", *network)
    assert selected.returncode == 0, selected.stderr[-3000:]
    assert len(json.loads(selected.stdout)["designs"]) == 5
    scripted = run_designrl(cwd, "select", "terrain=high", f"checkpoint={run_id}")
    assert scripted.returncode == 2 and scripted.stderr.count("\n") == 1, scripted.stderr
    assert "trained with controller learned (policy " in scripted.stderr
    assert "this config drives with scripted" in scripted.stderr
    ranked = run_designrl(
        cwd, "rank", "terrain=low", "trials=1", "sim.control_steps=40", "output=json", *learned
    )
    assert ranked.returncode == 0, ranked.stderr[-3000:]
    assert len(json.loads(ranked.stdout)["designs"]) == 12
    evaluated = run_designrl(
        cwd,
        "evaluate",
        *network,
        "evaluation=small",
        "evaluation.terrains_per_class=1",
        "sim.control_steps=20",
        "evaluation.output_dir=learned_evaluation",
    )
    assert evaluated.returncode == 0, evaluated.stderr[-3000:]
    eval_run = evaluated.stdout.split("MLflow run: ")[1].split()[0]
    params = _client(cwd).get_run(eval_run).data.params
    assert params["controller.name"] == "learned"
    assert params["controller.policy_sha256"] == read_policy(policy).sha256

    with explorer(cwd, *network) as app:
        assert call(app, "api/info")[1]["network"]["run_id"] == run_id
        assert select(app, 0.05, release=False)["designs"]
    refused = run_designrl(cwd, "explore", *learned, timeout=120)  # the scripted reference
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1, refused.stderr
    assert "trained with controller scripted; this config drives with learned" in refused.stderr
