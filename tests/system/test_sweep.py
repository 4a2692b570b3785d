"""``designrl train -m``: the sweep's jobs expanded and checked up front, the summary, and
real sweeps (basic launcher, joblib launcher, Optuna) through real Ray, PyBullet and a
SQLite MLflow store, read back through the MLflow client."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path
from typing import Any

import pytest

from designrl.apps.sweep.plan import validate_sweep
from designrl.apps.sweep.records import JobRecord, JobStatus, best_job, summary_tables
from designrl.errors import UsageError
from tests.system.servers import run_designrl


def _record(job: int, status: JobStatus = "FINISHED", **metrics: float) -> JobRecord:
    return JobRecord(
        sweep_id="sweep",
        job=job,
        overrides=(f"seed={job}",),
        status=status,
        episodes=30,
        run_id=f"run{job}",
        metrics=metrics,
    )


def test_the_best_job_follows_the_direction_and_skips_failed_and_missing_values() -> None:
    records = [
        _record(0, **{"eval/greedy_distance": 3.0}),
        _record(1, status="FAILED"),
        _record(2, **{"eval/greedy_distance": 5.0}),
        _record(3, **{"eval/greedy_distance": math.nan}),
        _record(4, **{"eval/greedy_distance": 1.0}),
    ]
    assert best_job(records, "eval/greedy_distance", "maximize") == 2
    assert best_job(records, "eval/greedy_distance", "minimize") == 4
    assert best_job(records, "perf/evals_per_s", "maximize") is None


def test_ties_go_to_the_earlier_job() -> None:
    records = [
        _record(0, **{"eval/greedy_distance": 2.0}),
        _record(1, **{"eval/greedy_distance": 2.0}),
    ]
    assert best_job(records, "eval/greedy_distance", "maximize") == 0
    assert best_job(records, "eval/greedy_distance", "minimize") == 0


def test_the_summary_lists_every_job_with_its_overrides_and_marks_the_best() -> None:
    records = [
        _record(0, **{"eval/greedy_distance": 3.25, "perf/evals_per_s": 2.0}),
        _record(1, status="FAILED"),
    ]
    markdown, table_csv, payload = summary_tables(records, "eval/greedy_distance", "maximize")
    rows = markdown.splitlines()
    assert rows[2].startswith("| 0 | seed=0 | FINISHED (best) | 30 | 3.25 |")
    assert rows[3].startswith("| 1 | seed=1 | FAILED |")
    assert "best job (maximize eval/greedy_distance): #0 seed=0 = 3.2500" in markdown
    assert table_csv.splitlines()[0].startswith(
        "job,overrides,status,episodes,eval/greedy_distance"
    )
    assert len(table_csv.splitlines()) == 3
    assert payload.best_job == 0 and len(payload.jobs) == 2


@pytest.mark.long
def test_a_grid_expands_like_hydras_basic_sweeper() -> None:
    assert validate_sweep(["seed=0,1,2", "dqn.lr=1e-3,3e-4"]) == 6
    assert validate_sweep(["hparams_search=dqn_grid"]) == 16
    # A command-line sweep adds a dimension; a fixed value replaces the grid's own.
    assert validate_sweep(["hparams_search=dqn_grid", "seed=0,1"]) == 32
    assert validate_sweep(["hparams_search=dqn_grid", "dqn.lr=1e-2"]) == 8
    # Optuna draws its jobs as it goes: only the fixed part is checked ahead.
    assert validate_sweep(["hparams_search=dqn_optuna"]) == 1


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["dqn.lr=1e-3,fast"], "'fast' of type 'str' could not be converted to Float"),
        (["dqn.lrr=1,2"], "Key 'lrr' not in 'DQNConfig'"),
        (["sweep.metric=reward"], "sweep.metric='reward': allowed: eval/greedy_distance"),
        (["sweep.direction=up"], "sweep.direction='up': allowed: maximize, minimize"),
        (
            ["train.episodes=10,60", "experiment=quick"],
            "needs an evaluation, but train.episodes=10",
        ),
        (["resume=abc"], "a sweep starts new runs"),
        (["dqn.lr=interval(1e-4,1e-3)"], "BasicSweeper does not support sweep type"),
        (["seed=0,1", "train.episodes=0"], "train.episodes=0: must be at least 1"),
        (
            ["hparams_search=dqn_optuna", "hydra.sweeper.direction=minimize"],
            "disagrees with sweep.direction='maximize'",
        ),
    ],
)
def test_a_bad_job_is_refused_before_anything_starts(overrides: list[str], message: str) -> None:
    with pytest.raises(UsageError, match=None) as caught:
        validate_sweep(overrides)
    assert message in str(caught.value)


# ---- real sweeps -----------------------------------------------------------------------


def _sweep(cwd: Path, *overrides: str) -> subprocess.CompletedProcess[str]:
    result = run_designrl(
        cwd,
        "train",
        "-m",
        "experiment=quick",
        "train.episodes=30",
        f"hydra.sweep.dir={cwd / 'multirun'}",
        *overrides,
    )
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    return result


def _runs(cwd: Path) -> tuple[Any, Any, list[Any]]:
    """(client, parent run, child runs by job number) of the one sweep in ``cwd``."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{cwd / 'mlflow.db'}")
    experiment = client.get_experiment_by_name("designrl")
    runs = client.search_runs([experiment.experiment_id])
    parents = [r for r in runs if r.data.tags.get("sweep_role") == "parent"]
    assert len(parents) == 1
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parents[0].info.run_id]
    children.sort(key=lambda r: int(r.data.tags["sweep_job"]))
    return client, parents[0], children


def _summary(client: Any, parent: Any, cwd: Path) -> dict[str, Any]:
    folder = cwd / "downloaded"
    folder.mkdir(exist_ok=True)
    path = client.download_artifacts(parent.info.run_id, "sweep/summary.json", str(folder))
    return dict(json.loads(Path(path).read_text()))


def _interval(run: Any) -> tuple[int, int]:
    return int(run.info.start_time), int(run.info.end_time)


@pytest.mark.slow
def test_a_two_job_sweep_is_one_parent_run_with_two_children_and_a_summary(
    tmp_path: Path,
) -> None:
    result = _sweep(tmp_path, "seed=0,1")
    client, parent, children = _runs(tmp_path)
    assert parent.info.status == "FINISHED"
    assert len(children) == 2 and all(c.info.status == "FINISHED" for c in children)
    sweep_id = parent.data.tags["sweep_id"]
    assert [c.data.tags["sweep_id"] for c in children] == [sweep_id, sweep_id]
    assert [c.data.tags["sweep_overrides"].split()[-1] for c in children] == ["seed=0", "seed=1"]
    assert [c.data.params["seed"] for c in children] == ["0", "1"]

    # The basic launcher runs the jobs one after another in one process, on one Ray runtime;
    # each job's actors are its own (the first job's were torn down: with one actor per CPU
    # the second job's could not have started otherwise).
    assert children[0].data.tags["ray.address"] == children[1].data.tags["ray.address"]
    pids = [set(c.data.tags["ray.actor_pids"].split(",")) for c in children]
    assert pids[0] and not pids[0] & pids[1]
    assert _interval(children[0])[1] <= _interval(children[1])[0]

    summary = _summary(client, parent, tmp_path)
    distances = [c.data.metrics["eval/greedy_distance"] for c in children]
    assert [j["run_id"] for j in summary["jobs"]] == [c.info.run_id for c in children]
    assert [j["metrics"]["eval/greedy_distance"] for j in summary["jobs"]] == pytest.approx(
        distances
    )
    best = max(range(2), key=lambda i: (distances[i], -i))
    assert summary["best_job"] == best
    assert parent.data.tags["best_run_id"] == children[best].info.run_id
    assert parent.data.metrics["best/eval/greedy_distance"] == pytest.approx(distances[best])
    artifacts = {a.path for a in client.list_artifacts(parent.info.run_id, "sweep")}
    assert artifacts == {
        "sweep/definition.yaml",
        "sweep/summary.md",
        "sweep/summary.csv",
        "sweep/summary.json",
    }
    # The table is printed at the end too.
    assert f"best job (maximize eval/greedy_distance): #{best}" in result.stdout
    assert (tmp_path / "multirun" / "summary.md").is_file()


@pytest.mark.long
@pytest.mark.slow
def test_parallel_joblib_jobs_share_one_ray_runtime(tmp_path: Path) -> None:
    _sweep(tmp_path, "seed=0,1", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2")
    _, parent, children = _runs(tmp_path)
    assert parent.info.status == "FINISHED" and parent.data.tags["launcher"] == "JoblibLauncher"
    assert len(children) == 2 and all(c.info.status == "FINISHED" for c in children)
    # One runtime (the launching process's) for both jobs, its 2 CPUs split between them...
    assert children[0].data.tags["ray.address"] == children[1].data.tags["ray.address"]
    assert [len(c.data.tags["ray.actor_pids"].split(",")) for c in children] == [1, 1]
    # ...and the jobs really ran at the same time.
    (start0, end0), (start1, end1) = _interval(children[0]), _interval(children[1])
    assert start0 < end1 and start1 < end0


@pytest.mark.slow
def test_an_optuna_search_optimizes_the_declared_metric(tmp_path: Path) -> None:
    _sweep(tmp_path, "hparams_search=dqn_optuna", "hydra.sweeper.n_trials=2")
    client, parent, children = _runs(tmp_path)
    assert parent.data.tags["sweeper"] == "OptunaSweeper" and len(children) == 2
    lrs = {c.data.params["dqn.lr"] for c in children}
    assert len(lrs) == 2 and "0.001" not in lrs  # drawn by the sampler, not the default
    results = (tmp_path / "multirun" / "optimization_results.yaml").read_text()
    summary = _summary(client, parent, tmp_path)
    best = next(j for j in summary["jobs"] if j["job"] == summary["best_job"])
    assert f"best_value: {best['metrics']['eval/greedy_distance']}" in results


@pytest.mark.slow
def test_an_unreachable_tracking_server_stops_the_sweep_before_any_job(tmp_path: Path) -> None:
    result = run_designrl(
        tmp_path,
        "train",
        "-m",
        "experiment=quick",
        "seed=0,1",
        "logger.tracking_uri=http://127.0.0.1:9",
        f"hydra.sweep.dir={tmp_path / 'multirun'}",
        timeout=300,
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "http://127.0.0.1:9 is unreachable" in lines[0], result.stderr
    assert not list((tmp_path / "multirun").glob("*/.hydra"))
