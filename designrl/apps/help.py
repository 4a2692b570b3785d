"""What ``designrl --help`` and ``designrl <command> --help`` print.

Each command names the top-level keys and the config sections it reads; their types,
defaults (as composed with the overrides given beside ``--help``) and one-line docs come
from the config dataclasses (``designrl.config.docs``), so the help cannot drift from the
schema.
"""

from __future__ import annotations

import json
import shutil
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass

from designrl.config.docs import FieldDoc, walk
from designrl.config.loading import group_options, load_config
from designrl.config.schema import AppConfig

# Either flag makes `designrl train` a Hydra multirun sweep.
MULTIRUN_FLAGS = ("-m", "--multirun")

SIMULATOR_SECTIONS = ("terrain", "sim", "controller", "robot", "design_space")


@dataclass(frozen=True)
class CommandSpec:
    """A command: its module under ``designrl.apps.commands``, what it does, the keys and
    sections it reads, and two examples."""

    module: str
    purpose: str
    keys: tuple[str, ...]
    sections: tuple[str, ...]
    examples: tuple[str, str]
    arguments: str = "[key=value ...]"
    # Every argument is a config override (a sweep aside), so the CLI checks the config
    # before the command's module imports torch, Ray and PyBullet, which takes seconds.
    checked_first: bool = False


COMMANDS: dict[str, CommandSpec] = {
    "simulate": CommandSpec(
        "simulate",
        "Simulate one design on a terrain and print each trial, the mean, min and max.",
        ("design", "trials", "seed", "output", "render", "render_file"),
        SIMULATOR_SECTIONS,
        (
            "designrl simulate design=lwl terrain=low terrain.seed=3",
            "designrl simulate design=wnw terrain=high output=json render=gif",
        ),
        checked_first=True,
    ),
    "rank": CommandSpec(
        "rank",
        "Simulate every valid design on one terrain and rank them by mean distance.",
        ("trials", "seed", "output", "plot"),
        SIMULATOR_SECTIONS,
        (
            "designrl rank terrain=high terrain.seed=3",
            "designrl rank terrain=mid plot=ranking.png output=json",
        ),
        checked_first=True,
    ),
    "train": CommandSpec(
        "train",
        "Train the design DQN on Ray rollout actors, tracked in MLflow; `-m` runs a Hydra "
        "multirun sweep (one MLflow parent run, a child run per job).",
        ("experiment_name", "seed", "trials", "resume"),
        ("train", "dqn", "replay", "ray", "logger", "sweep", *SIMULATOR_SECTIONS[1:]),
        (
            "designrl train experiment=quick",
            "designrl train -m dqn.lr=1e-3,3e-4 seed=0,1 hydra/launcher=joblib",
        ),
        "[-m] [key=value ...]",
        checked_first=True,
    ),
    "train-controller": CommandSpec(
        "train_controller",
        "Evolve the learned shared controller (the scripted gait with learned per-module "
        "reflexes) by evolution strategies on the Ray rollout actors, tracked in MLflow.",
        ("seed", "resume"),
        ("es", "train", "ray", "logger", *SIMULATOR_SECTIONS[1:]),
        (
            "designrl train-controller es.generations=5 'es.designs=[lwl,www]'",
            "designrl train-controller resume=<run folder>/controller_checkpoint.json",
        ),
        checked_first=True,
    ),
    "select": CommandSpec(
        "select",
        "Ranked designs for a terrain from a trained network (the paper's sampling tree), "
        "with estimated distances; no simulation.",
        ("checkpoint", "k", "samples", "mode", "seed", "output"),
        ("terrain", "design_space", "logger"),
        (
            "designrl select terrain=high",
            "designrl select checkpoint=checkpoints/run/checkpoint.pt terrain.seed=7 output=json",
        ),
        checked_first=True,
    ),
    "evaluate": CommandSpec(
        "evaluate",
        "The selector against exhaustive simulation on the actor pool: Table 1, held-out "
        "measures and baselines, written as markdown, CSV, JSON and plots, logged to MLflow.",
        ("checkpoint", "samples", "seed", "output"),
        ("evaluation", "ray", "logger", *SIMULATOR_SECTIONS),
        (
            "designrl evaluate evaluation=small",
            "designrl evaluate checkpoint=<MLflow run id> output=json",
        ),
        checked_first=True,
    ),
    "explore": CommandSpec(
        "explore",
        "The interactive explorer: a web app on 127.0.0.1 with terrain sliders, ranked "
        "designs and a live PyBullet view, or PyBullet's own window (gui=pybullet).",
        ("checkpoint", "gui"),
        ("explore", "logger", *SIMULATOR_SECTIONS),
        ("designrl explore", "designrl explore gui=pybullet explore.height=0.12"),
        checked_first=True,
    ),
    "bench": CommandSpec(
        "bench",
        "A benchmark, printed as JSON: sim, pipeline, learning, select, soak, explore, replay, "
        "truth, curve, real, controller.",
        ("seed", "trials", "samples", "checkpoint"),
        ("ray", "train", "dqn", "soak", "explore", "surrogate", *SIMULATOR_SECTIONS),
        ("designrl bench sim", "designrl bench soak soak.minutes=2"),
        "<sim|pipeline|learning|select|soak|explore|replay|truth|curve|real|controller> "
        "[key=value ...]",
    ),
    "urdf": CommandSpec(
        "urdf",
        "Write the URDF of every valid design (the checked-in urdf/ is this output).",
        (),
        ("robot", "design_space"),
        ("designrl urdf", "designrl urdf /tmp/asymmetric design_space=asymmetric"),
        "[DIR] [key=value ...]",
    ),
    "calibrate": CommandSpec(
        "calibrate",
        "Refit a trained network's uncertainty model (the std of each estimate) on "
        "train.calibration_terrains fresh simulated courses, in place.",
        ("checkpoint", "trials"),
        # Courses come from train.terrain (the run's distribution), not terrain.
        ("train", "ray", *SIMULATOR_SECTIONS[1:]),
        (
            "designrl calibrate checkpoint=checkpoints/run/checkpoint.pt",
            "designrl calibrate checkpoint=run.pt train.calibration_terrains=64",
        ),
        checked_first=True,
    ),
    "reference": CommandSpec(
        "reference",
        "Ship a training checkpoint's network as the package's reference network, with its "
        "provenance (train_command='...' records how it was trained).",
        ("checkpoint",),
        ("logger",),
        (
            "designrl reference checkpoint=checkpoints/run/checkpoint.pt",
            "designrl reference checkpoint=run.pt train_command='designrl train seed=1'",
        ),
    ),
}

BENCHMARK_HELP: dict[str, str] = {
    "sim": "seconds per 150-step trial and the simulator's overhead over bare PyBullet; "
    "with terrain.file, a dense map's collision representations against the exact boxes",
    "pipeline": "training against the simulator's limit, scaling, utilization, start-up, capacity",
    "learning": "train on 4 fixed courses, compare terminal Q-values with exhaustive simulation",
    "select": "selection latency against exhaustive simulation of the same terrain",
    "soak": "train while a random actor is SIGKILLed every minute; episodes lost, memory",
    "explore": "slider release to ranking on screen in headless Chromium, live-view frame rate",
    "replay": "sample and priority-update latency and memory at 10^6 transitions, vs TorchRL's",
    "truth": "the simulator against itself per trial count: how many trials a ground truth needs",
    "curve": "selection quality against training episodes per variant and seed, one plot",
    "real": "the selector on real elevation patches beside generated courses, with noise floors",
    "controller": "the learned controller against the scripted gait per design and class, and "
    "how much the ranking changes between them",
    "wheel-leg": "the wheel-leg (h) rolling, walking and both, on flat, low and high courses "
    "beside legs and wheels",
    "drift": "lopsided designs of a space with independent sides on flat ground: distance and "
    "lateral offset",
    "search": "the selector at 0 simulations against random search and TPE per simulation "
    "budget, on courses whose every design is simulated twice (truth and search)",
    "surrogate": "the selector against gradient-boosted trees on the corridor profile, fit on "
    "as many simulations as training spends, on evaluate's held-out courses",
}


def usage() -> str:
    lines = ["usage: designrl <command> [key=value ...]", "", "commands:"]
    for name, spec in COMMANDS.items():
        lines += textwrap.wrap(
            spec.purpose, width=92, initial_indent=f"  {name:<10} ", subsequent_indent=" " * 13
        )
    lines += [
        "",
        "Overrides are Hydra's: terrain=<flat|low|mid|high|random|mixed>, terrain.seed=N, ...",
        "designrl <command> --help lists a command's keys; --cfg job prints the composed config.",
    ]
    return "\n".join(lines)


def _wrap(text: str, indent: int, width: int) -> list[str]:
    return textwrap.wrap(text, width=max(40, width - indent)) or [""]


def _rows(docs: Sequence[FieldDoc], width: int) -> list[str]:
    lines = []
    for doc in docs:
        default = json.dumps(doc.default) if not isinstance(doc.default, str) else doc.default
        lines.append(f"  {doc.key}: {doc.type} = {default}")
        text = f"{doc.doc} Allowed: {doc.allowed}." if doc.allowed else doc.doc
        lines += [f"      {line}" for line in _wrap(text, 6, width)] if text else []
    return lines


def command_help(name: str, overrides: Sequence[str], benchmark: str | None = None) -> str:
    """A command's purpose, keys (type = default, doc), config sections and examples."""
    spec = COMMANDS[name]
    config: AppConfig = load_config(list(overrides))
    width = min(100, shutil.get_terminal_size((100, 24)).columns)
    docs = list(walk(AppConfig, values=config))
    purpose = BENCHMARK_HELP[benchmark] if benchmark else spec.purpose
    title = f"designrl {name}{' ' + benchmark if benchmark else ''}"
    lines = [
        f"usage: designrl {name} {spec.arguments}",
        "",
        *_wrap(f"{title}: {purpose}", 0, width),
    ]
    if name == "bench" and not benchmark:
        lines += ["", "benchmarks:"] + [f"  {k:<9} {v}" for k, v in BENCHMARK_HELP.items()]
    if spec.keys:
        lines += ["", "keys (key=value; type = default as composed):"]
        lines += _rows([d for d in docs if d.key in spec.keys], width)
    for section in spec.sections:
        presets = group_options(section)
        choice = f" (presets: {section}=<{'|'.join(presets)}>)" if presets else ""
        lines += ["", f"{section}{choice}:"]
        lines += _rows([d for d in docs if d.key.startswith(f"{section}.")], width)
    lines += ["", "examples:", *[f"  {example}" for example in spec.examples]]
    lines += ["", f"designrl {name} --cfg job [key=value ...] prints the composed config."]
    return "\n".join(lines)
