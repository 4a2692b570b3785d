"""``designrl train experiment=quick`` end to end: real Ray actors, real PyBullet, a real
SQLite MLflow store in a temporary folder, read back through the MLflow client."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from tests.system.servers import run_designrl

pytestmark = pytest.mark.slow


def train(cwd: Path, *overrides: str) -> subprocess.CompletedProcess[str]:
    return run_designrl(cwd, "train", "experiment=quick", *overrides)


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """A quick run of 30 episodes, then the same run resumed to 60 by its MLflow run id; an
    ensemble of 3 heads, calibrated at the end of each."""
    cwd = tmp_path_factory.mktemp("train")
    first = train(cwd, "train.episodes=30", "dqn.heads=3")
    assert first.returncode == 0, first.stderr[-3000:]
    run_id = first.stdout.split("MLflow run: ")[1].split()[0]
    second = train(cwd, "train.episodes=60", "dqn.heads=3", f"resume={run_id}")
    assert second.returncode == 0, second.stderr[-3000:]
    assert f"MLflow run: {run_id}" in second.stdout
    return cwd, run_id


def _client(cwd: Path):  # type: ignore[no-untyped-def]
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=f"sqlite:///{cwd / 'mlflow.db'}")


def test_the_run_has_params_tags_and_the_resolved_config(finished_run: tuple[Path, str]) -> None:
    cwd, run_id = finished_run
    run = _client(cwd).get_run(run_id)
    assert run.info.status == "FINISHED"
    assert run.info.run_name.startswith("quick__seed0__")
    params = run.data.params
    assert params["dqn.lr"] == "0.001" and params["train.episodes"] == "30"
    assert params["design_space.name"] == "symmetric"
    assert run.data.tags["experiment"] == "quick" and len(run.data.tags["git_commit"]) >= 7
    config = _client(cwd).download_artifacts(run_id, "config.yaml", str(cwd))
    assert "experiment_name: quick" in Path(config).read_text()


def test_metrics_have_every_step_once_across_the_resume(finished_run: tuple[Path, str]) -> None:
    cwd, run_id = finished_run
    client = _client(cwd)
    for key in (
        "train/episode_reward",
        "train/temperature",
        "train/replay_size",
        "perf/evals_per_s",
        "perf/actor_utilization",
    ):
        steps = [m.step for m in client.get_metric_history(run_id, key)]
        assert steps == list(range(5, 61, 5)), (key, steps)
    losses = client.get_metric_history(run_id, "train/td_loss")
    assert losses and all(m.value == m.value for m in losses)  # present and not NaN
    assert client.get_metric_history(run_id, "eval/greedy_distance")
    assert client.get_metric_history(run_id, "train/replay_size")[-1].value == 180


def test_checkpoint_and_model_are_logged(finished_run: tuple[Path, str]) -> None:
    import mlflow

    cwd, run_id = finished_run
    client = _client(cwd)
    assert [a.path for a in client.list_artifacts(run_id, "checkpoints")] == [
        "checkpoints/checkpoint.pt"
    ]
    experiment = client.get_run(run_id).info.experiment_id
    models = client.search_logged_models(experiment_ids=[experiment])
    mine = [m for m in models if m.source_run_id == run_id]
    assert len(mine) == 2 and {m.name for m in mine} == {"q_network"}
    mlflow.set_tracking_uri(f"sqlite:///{cwd / 'mlflow.db'}")
    info = mlflow.models.get_model_info(f"models:/{mine[0].model_id}")
    inputs = {spec.name: spec.shape for spec in info.signature.inputs.inputs}
    assert inputs == {"terrain": (-1, 50, 20), "state": (-1, 12)}


def test_local_checkpoint_folder_and_no_stray_outputs(finished_run: tuple[Path, str]) -> None:
    cwd, _ = finished_run
    checkpoints = list((cwd / "checkpoints").glob("*/checkpoint.pt"))
    assert len(checkpoints) == 2  # the first run's, and the resumed run's copy
    assert not (cwd / "outputs").exists()


def test_select_reads_the_trained_network_from_its_run(finished_run: tuple[Path, str]) -> None:
    import json

    cwd, run_id = finished_run
    result = run_designrl(cwd, "select", f"checkpoint={run_id}", "terrain=high", "output=json")
    assert result.returncode == 0, result.stderr[-2000:]
    record = json.loads(result.stdout)
    assert record["terrain"]["preset"] == "high" and record["mode"] == "sample"
    counts = sum(d["count"] for d in record["designs"]) + record["invalid_samples"]
    estimates = [d["estimate"] for d in record["designs"]]
    assert estimates == sorted(estimates, reverse=True) and counts <= 100
    exhaustive = run_designrl(
        cwd,
        "select",
        f"checkpoint={run_id}",
        "terrain=high",
        "output=json",
        "mode=exhaustive",
        "k=12",
    )
    everything = {d["design"]: d["estimate"] for d in json.loads(exhaustive.stdout)["designs"]}
    assert len(everything) == 12
    for d in record["designs"]:
        assert d["estimate"] == pytest.approx(everything[d["design"]], abs=1e-3)
    # The same network read back as the MLflow model the run logged.
    client = _client(cwd)
    experiment = client.get_run(run_id).info.experiment_id
    model = max(
        (
            m
            for m in client.search_logged_models(experiment_ids=[experiment])
            if m.source_run_id == run_id
        ),
        key=lambda m: m.creation_timestamp,
    )
    by_model = run_designrl(
        cwd,
        "select",
        f"checkpoint=models:/{model.model_id}",
        "terrain=high",
        "output=json",
        "mode=exhaustive",
        "k=12",
    )
    assert by_model.returncode == 0, by_model.stderr[-2000:]
    for d in json.loads(by_model.stdout)["designs"]:
        assert d["estimate"] == pytest.approx(everything[d["design"]], abs=1e-3)


def test_select_verify_simulates_the_most_hopeful_designs_and_ranks_them_first(
    finished_run: tuple[Path, str],
) -> None:
    import json

    cwd, run_id = finished_run
    calibrated = _client(cwd).get_run(run_id).data.metrics
    assert {
        "calibration/scale",
        "calibration/floor",
        "calibration/step_scale",
        "calibration/within_1std",
        # one floor per course-height band: three default edges, four bands
        *(f"calibration/band_floor_{b}" for b in range(4)),
    } <= set(calibrated)
    # What the model was fitted on is kept in MLflow, every sample with its trials.
    client = _client(cwd)
    kept = [a.path for a in client.list_artifacts(run_id, "calibration")]
    assert kept == ["calibration/checkpoint.calibration.json"]
    document = json.loads(
        Path(client.download_artifacts(run_id, kept[0], str(cwd / "kept"))).read_text()
    )
    assert document["model"]["step_scale"] == calibrated["calibration/step_scale"]
    assert document["model"]["band_floors"] == [
        calibrated[f"calibration/band_floor_{b}"] for b in range(4)
    ]
    assert len(document["samples"]) == document["model"]["designs"] > 0

    def select_verified() -> subprocess.CompletedProcess[str]:
        return run_designrl(
            cwd,
            "select",
            f"checkpoint={run_id}",
            "terrain=high",
            "verify=3",
            "output=json",
            "evaluation.truth_trials=2",
            "sim.control_steps=40",
        )

    result = select_verified()
    assert result.returncode == 0, result.stderr[-3000:]
    answer = json.loads(result.stdout)
    designs = answer["designs"]
    assert all({"design", "estimate", "std", "count"} <= set(d) for d in designs)
    assert all(isinstance(d["std"], float) and d["std"] > 0 for d in designs)
    verified, rest = designs[:3], designs[3:]
    assert all(set(d["simulated"]) == {"mean", "min", "max", "trials"} for d in verified)
    assert all(d["simulated"]["trials"] == 2 for d in verified)
    assert all(
        d["simulated"]["min"] <= d["simulated"]["mean"] <= d["simulated"]["max"] for d in verified
    )
    means = [d["simulated"]["mean"] for d in verified]
    assert means == sorted(means, reverse=True)  # ranked by simulation
    assert all("simulated" not in d for d in rest)
    assert answer["verify"]["k"] == 3 and answer["verify"]["simulated"] == 3
    # Asked again, the cache answers: nothing simulated, the same numbers.
    again = select_verified()
    repeat = json.loads(again.stdout)
    assert repeat["verify"]["cached"] == 3 and repeat["designs"] == designs


def test_evaluate_logs_tables_plots_and_gifs_linked_to_the_training_run(
    finished_run: tuple[Path, str],
) -> None:
    import json

    cwd, run_id = finished_run
    result = run_designrl(
        cwd,
        "evaluate",
        f"checkpoint={run_id}",
        "evaluation=small",
        "evaluation.gifs=true",
        "sim.control_steps=20",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "### Table 1" in result.stdout and "top-1 regret" in result.stdout
    eval_run = result.stdout.split("MLflow run: ")[1].split()[0]
    client = _client(cwd)
    run = client.get_run(eval_run)
    assert run.info.status == "FINISHED"
    assert run.data.tags["mlflow.parentRunId"] == run_id
    names = {a.path.split("/")[-1] for a in client.list_artifacts(eval_run, "evaluation")}
    assert {
        "evaluation.md",
        "evaluation.csv",
        "evaluation.json",
        "designs.csv",
        "table1_low.png",
        "table1_mid.png",
        "table1_high.png",
        "learning_curves.png",
    } <= names
    assert sum(n.endswith(".gif") for n in names) == 3
    summary = json.loads(
        Path(
            client.download_artifacts(eval_run, "evaluation/evaluation.json", str(cwd))
        ).read_text()
    )
    for terrain_class in ("low", "mid", "high"):
        entry = summary["classes"][terrain_class]
        assert set(entry) >= {"overlap_top5", "spearman", "kendall", "regret_top1", "mae"}
        assert set(entry["baselines"]) == {"best_on_average", "hand_rule", "random"}
        # The simulator against itself, and the selector against every other ranker.
        assert 0 <= entry["noise_floor"]["overlap_top5"] <= 5
        assert 0 <= entry["class_constant"]["overlap_top5"] <= 5
        references = {"class_constant", "noise_floor"}
        assert set(entry["selector_minus"]) == {*entry["baselines"], *references}
        assert 0 <= entry["calibration"]["within_1std"] <= entry["calibration"]["within_2std"] <= 1
        for c in entry["selector_minus"].values():
            assert c["low"] <= c["mean"] <= c["high"] and c["verdict"] in {"better", "worse", "tie"}
        assert 0 <= entry["overlap_top5"] <= 5 and -1 <= entry["spearman"] <= 1
        knowledge = entry["course_knowledge"]
        assert -1 <= knowledge["network"] <= 1 and -1 <= knowledge["replica"] <= 1
        logged = run.data.metrics[f"evaluate/{terrain_class}/course_knowledge/network"]
        assert logged == knowledge["network"]
    assert [row["class"] for row in summary["table1"]] == ["low", "mid", "high"]
    assert "evaluate/low/selector/regret_top1" in run.data.metrics
    assert "evaluate/high/selector_minus_random/regret_top1_low" in run.data.metrics
    assert "noise_floor" in result.stdout and "paired by course" in result.stdout
    assert "Calibration of the estimates' standard deviations" in result.stdout
    assert "What the estimates know of each course beyond its class" in result.stdout
    assert "evaluate/mid/calibration/within_2std" in run.data.metrics
    # How fast the machine ran physics, beside the wall time it explains.
    speed = summary["machine_speed"]
    assert 0 < speed["bare_pybullet_s"] < 1.5 * speed["trial_s"] and speed["repeats"] == 3
    assert "Machine speed at the start: a trial of lll" in result.stdout
    assert run.data.metrics["evaluate/machine/bare_pybullet_s"] == speed["bare_pybullet_s"]


@pytest.mark.long
def test_two_deterministic_runs_with_one_seed_end_with_equal_weights(tmp_path: Path) -> None:
    """Real Ray actors finish in their own order; ``train.deterministic`` takes results in
    episode order, so the networks match to the last bit."""
    import torch

    from designrl.rl.checkpoint import load_checkpoint

    weights = []
    for name in ("first", "second"):
        (tmp_path / name).mkdir()
        result = train(
            tmp_path / name, "logger=none", "train.episodes=40", "train.deterministic=true"
        )
        assert result.returncode == 0, result.stderr[-3000:]
        checkpoint = Path(result.stdout.split("checkpoint: ")[1].split()[0])
        weights.append(load_checkpoint(checkpoint)["learner"]["online"])
    assert weights[0].keys() == weights[1].keys()
    for key in weights[0]:
        assert torch.equal(weights[0][key], weights[1][key]), key
