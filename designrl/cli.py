"""Command line: ``designrl <command> [hydra overrides ...]``.

This is the only module that sees Hydra or a DictConfig. It composes ``conf/`` with the
user's overrides, converts the result into the typed ``AppConfig`` (which validates every
key and type), runs the command, and turns every ``UsageError`` or config error into one
line on stderr with exit code 2. Quick commands use Hydra's compose API, so they create no
output folders.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from designrl.errors import ServiceError, UsageError

CONF_DIR = Path(os.environ.get("DESIGNRL_CONF", Path(__file__).resolve().parent.parent / "conf"))
USAGE = """usage: designrl <command> [key=value ...]

commands:
  simulate   simulate one design: design=lwl terrain=low terrain.seed=3 [output=json]
  rank       simulate every valid design on a terrain and rank them [output=json]
  train      train the design DQN on Ray rollout actors [experiment=quick|paper] [resume=...]
  train -m   a Hydra multirun sweep: train -m dqn.lr=1e-3,3e-4 seed=0,1 [hparams_search=...]
  select     ranked designs for a terrain from a trained network: checkpoint=... terrain=high
  evaluate   the selector against exhaustive simulation (Table 1, held-out measures, baselines)
  explore    interactive explorer on http://127.0.0.1:8765/ [checkpoint=...] [gui=pybullet]
  bench sim  time the simulator against bare PyBullet (prints JSON); also pipeline, learning,
             select, soak, explore (the explorer in headless Chromium)
  urdf [DIR] write the URDF of every valid design (default: urdf/)

Overrides are Hydra's: terrain=<flat|low|mid|high|random>, terrain.file=PATH, trials=N, ...
"""


def _group_options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def _one_line(error: BaseException) -> str:
    """Hydra and OmegaConf errors span several lines; keep the lines that name the problem."""
    message = str(error)
    if error.__cause__ is not None and str(error.__cause__) not in message:
        message += "\n" + str(error.__cause__)
    keep = []
    for line in message.splitlines():
        line = line.strip()
        if not line or line.startswith(("object_type", "reference_type", "To append", "    ")):
            continue
        if line not in keep:
            keep.append(line)
    return "; ".join(keep)


def load_config(overrides: Sequence[str]) -> Any:
    """Compose ``conf/`` with overrides and return the validated ``AppConfig``."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException, MissingConfigException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from designrl.config import register_configs

    register_configs()
    for override in overrides:
        if "=" not in override:
            raise UsageError(f"argument {override!r} is not a key=value override")
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            config = compose("config", overrides=list(overrides))
        return OmegaConf.to_object(config)
    except MissingConfigException as error:
        text = str(error)
        for group in (
            "design_space",
            "robot",
            "terrain",
            "sim",
            "controller",
            "dqn",
            "replay",
            "train",
            "ray",
            "logger",
            "experiment",
        ):
            if f"'{group}/" in text:
                bad = text.split(f"'{group}/", 1)[1].split("'", 1)[0]
                allowed = ", ".join(_group_options(group))
                raise UsageError(f"unknown {group} preset {bad!r} (allowed: {allowed})") from None
        raise UsageError(_one_line(error)) from None
    except (HydraException, OmegaConfBaseException, ValueError) as error:
        raise UsageError(f"bad config: {_one_line(error)}") from None


def _trials(config: Any) -> int:
    trials = config.trials if config.trials is not None else config.sim.trials
    if not 1 <= trials <= 1000:
        raise UsageError(f"trials={trials}: must be between 1 and 1000")
    return int(trials)


def _output(config: Any) -> str:
    if config.output not in ("table", "json"):
        raise UsageError(f"output={config.output!r}: allowed: table, json")
    return str(config.output)


@contextlib.contextmanager
def _stdout_for_json_only() -> Iterator[None]:
    """While the work runs, anything printed to stdout goes to stderr: Ray prints its
    worker-death notices to stdout from a thread of its own. Ray is left before the JSON
    is printed, so nothing can follow it."""
    with contextlib.redirect_stdout(sys.stderr):
        try:
            yield
        finally:
            if "ray" in sys.modules:
                from designrl.distributed import disconnect

                disconnect()


def _check_writable(path_text: str, key: str, suffix: str) -> None:
    """Refuse an output path before any work is done, not after."""
    path = Path(path_text)
    if path.suffix.lower() != suffix:
        raise UsageError(f"{key}={path_text!r}: must end in {suffix}")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK) or path.is_dir():
        raise UsageError(
            f"{key}={path_text!r}: cannot write there ({folder} is not a writable folder)"
        )


def run_simulate(overrides: Sequence[str]) -> int:
    from designrl.evaluation_io import terrain_summary
    from designrl.factory import make_design_space, make_evaluator
    from designrl.terrain import make_height_map

    config = load_config(overrides)
    output, trials = _output(config), _trials(config)
    space = make_design_space(config)
    design = space.parse(str(config.design))
    recording: Path | None = None
    if config.render is not None:
        if config.render not in ("gif", "mp4"):
            raise UsageError(f"render={config.render!r}: allowed: gif, mp4")
        default = f"{design}_{config.terrain.name}_seed{config.terrain.seed}.{config.render}"
        recording = Path(config.render_file or default)
        _check_writable(str(recording), "render_file", f".{config.render}")
    height_map = make_height_map(config.terrain)
    with make_evaluator(config, space) as evaluator:
        if recording is not None:
            from designrl.render import record_rollout

            record_rollout(evaluator, design, height_map, config.seed, recording)
        result = evaluator.evaluate(design, height_map, trials, config.seed)
    if output == "json":
        print(
            json.dumps(
                {
                    "design": result.design,
                    "terrain": terrain_summary(config.terrain, height_map),
                    "trials": [round(d, 4) for d in result.distances],
                    "mean": round(result.mean, 4),
                    "min": round(result.min, 4),
                    "max": round(result.max, 4),
                    "failed": result.failed,
                }
            )
        )
    else:
        print(f"design {result.design} on {terrain_summary(config.terrain, height_map)['label']}")
        for i, trial in enumerate(result.trials):
            note = f"  (failed: {trial.failure})" if trial.failure else ""
            print(f"  trial {i + 1}: {trial.distance:6.2f} m{note}")
        print(f"  mean {result.mean:.2f} m, min {result.min:.2f}, max {result.max:.2f}")
        if recording is not None:
            print(f"  rollout of trial 1 written to {recording}")
    return 0


def run_rank(overrides: Sequence[str]) -> int:
    from designrl.evaluation_io import format_ranking, ranking_json, terrain_summary
    from designrl.factory import make_design_space, make_evaluator
    from designrl.ranking import rank_designs
    from designrl.terrain import make_height_map

    config = load_config(overrides)
    output, trials = _output(config), _trials(config)
    if config.plot:
        _check_writable(config.plot, "plot", ".png")
    space = make_design_space(config)
    height_map = make_height_map(config.terrain)
    with make_evaluator(config, space) as evaluator:
        results = rank_designs(
            evaluator, space.valid_designs(), height_map, trials, config.seed, progress=True
        )
    summary = terrain_summary(config.terrain, height_map)
    if config.plot:
        from designrl.plots import save_ranking_plot

        save_ranking_plot(Path(config.plot), summary["label"], height_map, results)
    if output == "json":
        print(json.dumps(ranking_json(summary, results)))
    else:
        print(format_ranking(summary, results))
        if config.plot:
            print(f"plot written to {config.plot}")
    return 0


def run_train(overrides: Sequence[str]) -> int:
    if "-m" in overrides or "--multirun" in overrides:
        from designrl.sweep import run_sweep

        return run_sweep([o for o in overrides if o not in ("-m", "--multirun")])
    from designrl.train_job import train

    config = load_config(overrides)
    summary = train(config, progress=True)
    print(
        f"trained {summary.episodes} episodes, {summary.updates} updates, "
        f"{summary.evals_per_s:.2f} evaluations/s, actor utilization "
        f"{summary.actor_utilization:.2f}, actor restarts {summary.restarts}"
    )
    for key, value in summary.last_eval.items():
        print(f"  {key}: {value:.3f}")
    print(f"checkpoint: {summary.checkpoint}")
    if summary.run_id:
        print(
            f"MLflow run: {summary.run_id} (mlflow ui --backend-store-uri <store>, "
            f"or designrl train resume={summary.run_id})"
        )
    return 0


def run_select(overrides: Sequence[str]) -> int:
    import numpy as np

    from designrl.evaluation_io import terrain_summary
    from designrl.factory import make_design_space
    from designrl.inference import check_compatible, load_selector
    from designrl.selection import exhaustive_ranking, sampling_tree
    from designrl.terrain import make_height_map, observation_grid

    config = load_config(overrides)
    output = _output(config)
    if config.mode not in ("sample", "exhaustive"):
        raise UsageError(f"mode={config.mode!r}: allowed: sample, exhaustive")
    if not 1 <= config.samples <= 100_000:
        raise UsageError(f"samples={config.samples}: must be between 1 and 100000")
    space = make_design_space(config)
    if not 1 <= config.k <= len(space.valid_designs()):
        raise UsageError(
            f"k={config.k}: must be between 1 and {len(space.valid_designs())}, "
            "the number of valid designs"
        )
    from designrl.reference import reference_checkpoint

    selector = load_selector(config.checkpoint or str(reference_checkpoint()), config.logger)
    check_compatible(selector, space, config.terrain.observation)
    height_map = make_height_map(config.terrain)
    grid = observation_grid(height_map, config.terrain.observation)
    if config.mode == "exhaustive":
        ranked, invalid = exhaustive_ranking(selector.network, space, grid), 0
    else:
        ranked, invalid = sampling_tree(
            selector.network, space, grid, config.samples, rng=np.random.default_rng(config.seed)
        )
    shown = ranked[: config.k]
    summary = terrain_summary(config.terrain, height_map)
    if output == "json":
        print(
            json.dumps(
                {
                    "terrain": summary,
                    "mode": config.mode,
                    "samples": config.samples if config.mode == "sample" else None,
                    "invalid_samples": invalid,
                    "designs": [
                        {
                            "design": str(r.design),
                            "estimate": round(r.estimate, 4),
                            "count": r.count,
                        }
                        for r in shown
                    ],
                }
            )
        )
        return 0
    print(
        f"designs for {summary['label']} (tallest block {summary['max_height_m']:.3f} m), "
        f"{config.mode} mode, from {selector.source}"
    )
    print(f"{'rank':>4}  {'design':<8}{'estimate m':>11}  {'sampled':>7}")
    for rank, r in enumerate(shown, start=1):
        sampled = f"{r.count}/{config.samples}" if config.mode == "sample" else "-"
        print(f"{rank:>4}  {r.design!s:<8}{r.estimate:>11.2f}  {sampled:>7}")
    if config.mode == "sample":
        print(f"  {invalid} of {config.samples} samples were invalid designs (not listed)")
    return 0


def run_evaluate(overrides: Sequence[str]) -> int:
    from designrl.eval_job import evaluate
    from designrl.evaluation_report import json_summary, markdown

    config = load_config(overrides)
    output = _output(config)
    with _stdout_for_json_only() if output == "json" else contextlib.nullcontext():
        report, folder, run_id = evaluate(config, progress=True)
    if output == "json":
        print(json.dumps(json_summary(report)))
        return 0
    print(markdown(report))
    print(f"written to {folder}")
    if run_id:
        print(f"MLflow run: {run_id}")
    return 0


def run_explore(overrides: Sequence[str]) -> int:
    """``designrl explore``: the web app (default) or PyBullet's own window (gui=pybullet)."""
    from designrl.explorer.controls import check_explore_config
    from designrl.factory import make_design_space
    from designrl.inference import load_selector
    from designrl.reference import reference_checkpoint

    config = load_config(overrides)
    if config.gui not in ("browser", "pybullet"):
        raise UsageError(f"gui={config.gui!r}: allowed: browser, pybullet")
    check_explore_config(config.explore)
    space = make_design_space(config)
    if config.gui == "pybullet":
        from designrl.explorer.desktop import check_display

        check_display()  # before loading anything: PyBullet exits the process without one
    from designrl.explorer.session import ExplorerSession

    selector = load_selector(config.checkpoint or str(reference_checkpoint()), config.logger)
    session = ExplorerSession(config, space, selector)
    if config.gui == "pybullet":
        from designrl.explorer.desktop import run_desktop

        return run_desktop(session)
    from designrl.explorer.app import serve

    return serve(session)


def run_reference(overrides: Sequence[str]) -> int:
    """Ship a training checkpoint's network as the reference: ``designrl reference
    checkpoint=PATH [train_command='...']``."""
    import json as json_module
    import time

    from designrl.checkpoint import load_checkpoint
    from designrl.reference import REFERENCE_DIR, export_network
    from designrl.tracking import git_commit

    command = [o for o in overrides if o.startswith("train_command=")]
    config = load_config([o for o in overrides if not o.startswith("train_command=")])
    if not config.checkpoint or not Path(config.checkpoint).is_file():
        raise UsageError(f"checkpoint={config.checkpoint!r}: give a training checkpoint file")
    payload = load_checkpoint(Path(config.checkpoint))
    training_commit = "unknown"
    if payload.get("run_id") and config.logger.name == "mlflow":
        from mlflow.tracking import MlflowClient

        from designrl.tracking import default_tracking_uri

        try:
            run = MlflowClient(default_tracking_uri(config.logger)).get_run(payload["run_id"])
            training_commit = run.data.tags.get("git_commit", "unknown")
        except Exception:  # the training store is elsewhere: the commit stays unknown
            pass
    provenance = {
        "train_command": command[0].split("=", 1)[1] if command else "designrl train",
        "training_commit": training_commit,
        "export_commit": git_commit(),
        "exported": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "episodes": int(payload["counters"]["completed"]),
        "training_run_id": payload.get("run_id"),
        "config": json_module.loads(payload["config"]),
    }
    path = export_network(Path(config.checkpoint), REFERENCE_DIR / "q_network.pt", provenance)
    print(f"reference checkpoint written to {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0


def run_bench(argv: Sequence[str]) -> int:
    from designrl import bench, soak
    from designrl.explorer.benchmark import bench_explore

    benches: dict[str, Callable[[Any], dict[str, Any]]] = {
        "sim": bench.bench_sim,
        "pipeline": bench.bench_pipeline,
        "learning": bench.bench_learning,
        "select": bench.bench_select,
        "soak": soak.bench_soak,
        "explore": bench_explore,
    }
    if not argv or argv[0] not in benches:
        given = argv[0] if argv else "(none)"
        raise UsageError(f"unknown benchmark {given!r} (allowed: {', '.join(benches)})")
    config = load_config(argv[1:])
    with _stdout_for_json_only():
        figures = benches[argv[0]](config)
    print(json.dumps(figures, indent=2))
    return 0


def run_urdf(argv: Sequence[str]) -> int:
    """Write the URDF of every valid design: ``designrl urdf [DIR] [key=value ...]``."""
    from designrl.factory import make_design_space
    from designrl.robot import write_urdfs

    directory = Path(argv[0]) if argv and "=" not in argv[0] else Path("urdf")
    config = load_config([a for a in argv if "=" in a])
    for path in write_urdfs(make_design_space(config), config.robot, directory):
        print(path)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``designrl`` console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    # MLflow and Alembic announce store creation at INFO on stderr; errors must stay one line.
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "WARNING")
    for name in ("mlflow", "alembic"):
        logging.getLogger(name).setLevel(logging.WARNING)
    commands: dict[str, Callable[[Sequence[str]], int]] = {
        "simulate": run_simulate,
        "rank": run_rank,
        "train": run_train,
        "select": run_select,
        "evaluate": run_evaluate,
        "explore": run_explore,
        "bench": run_bench,
        "urdf": run_urdf,
        "reference": run_reference,
    }
    if not args or args[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0 if args else 2
    command = commands.get(args[0])
    try:
        if command is None:
            raise UsageError(f"unknown command {args[0]!r} (allowed: {', '.join(commands)})")
        return command(args[1:])
    except UsageError as error:
        print(f"designrl: error: {error}", file=sys.stderr)
        return 2
    except ServiceError as error:
        print(f"designrl: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("designrl: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head`: stop quietly
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - nothing may be written after this
        return 0


if __name__ == "__main__":
    sys.exit(main())
