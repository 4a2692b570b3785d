"""``designrl bench search``: the trained selector, which answers a new terrain with no
simulation, against per-terrain search given a budget of simulations.

On ``search.courses_per_class`` held-out courses of every class (``evaluate``'s courses),
every valid design is simulated twice with independent trial seeds: seed set 0 is the
ground truth, seed set 1 is what a search sees when it simulates a design. So a search pays
for its simulations as any user's would (its answers are noisy), it is judged by a
measurement it never saw, and both tables are built once, on the actor pool, through
``evaluate``'s simulation cache.

- Random search: ``B`` distinct valid designs drawn uniformly; it picks the best it saw.
- TPE (Optuna's tree-structured Parzen estimator) over one categorical per slot, a
  required slot's choices without the empty module, so every proposal is valid. A design
  proposed again is answered from what it already saw and costs nothing, and the next
  trial is an unseen design drawn uniformly (TPE near its optimum repeats itself and would
  stall); the share of such draws is reported.
- The selector: its top estimate (0 simulations), and ``verify=K`` (the K most hopeful
  designs simulated, the best of them picked).
- Exhaustive: the best of seed set 1 over every design, judged by seed set 0: what a
  search with unlimited budget reaches, the noise floor of the truth itself.

Regret is ``(best true mean - true mean of the pick) / best true mean``, in per cent. Per
class and method: the mean over courses and search seeds. The break-even is the smallest
budget at which a search's mean regret is at most the selector's.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from designrl.apps.evaluation_run import class_presets
from designrl.config.schema import AppConfig, SearchConfig, TerrainConfig
from designrl.evaluate.comparison import test_seed
from designrl.evaluate.measures import regret
from designrl.evaluate.plots import save_search_plot
from designrl.rl.rollouts import PoolOnDemand, make_rollout_pool
from designrl.rl.simulation_jobs import JobCounts, SimulationJob, simulate_jobs, truth_seed
from designrl.rl.uncertainty import terminal_estimates
from designrl.select.reference import reference_checkpoint
from designrl.select.selector import check_compatible, load_selector
from designrl.select.verify import Candidate, most_hopeful
from designrl.sim.cache import close_store, open_store, simulator_key
from designrl.sim.design import DesignSpace
from designrl.sim.factory import make_design_space
from designrl.sim.terrain import HeightMap, generate_height_map, observation_grid

TRUTH, SEEN = 0, 1  # seed sets: the ground truth, and what searches simulate
# A held-out course: (class, its terrain config), and its height map.
Course = tuple[tuple[str, TerrainConfig], HeightMap]


def random_search(designs: Sequence[str], seen: dict[str, float], budget: int, seed: int) -> str:
    """The best (by ``seen``) of ``budget`` distinct designs drawn uniformly."""
    rng = np.random.default_rng(seed)
    drawn = rng.choice(len(designs), size=min(budget, len(designs)), replace=False)
    picked: list[str] = [designs[int(i)] for i in drawn]
    return max(picked, key=lambda d: (seen[d], d))


@dataclass(frozen=True)
class TpeRun:
    """What one TPE run found within each budget, and how many of its simulations were
    uniform draws that replaced a repeated proposal."""

    best: dict[int, str]
    forced: int


def tpe_search(
    space: DesignSpace, seen: dict[str, float], budgets: Sequence[int], seed: int
) -> TpeRun:
    """Optuna's TPE over the slots, maximizing ``seen``: the best design found within each
    budget of distinct simulations (one run; a smaller budget is its beginning)."""
    import optuna  # the sweeper's dependency; imported here, it takes a second

    optuna.logging.set_verbosity(logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    sampler = optuna.samplers.TPESampler(seed=seed)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    choices = [
        [m for m in space.modules if i not in space.required or m != space.empty_module]
        for i in range(space.n_slots)
    ]
    simulated: list[str] = []
    known: set[str] = set()
    best: dict[int, str] = {}
    rng = np.random.default_rng(seed)
    unseen = list(seen)
    forced = 0
    while len(simulated) < min(max(budgets), len(seen)):
        trial = study.ask()
        design = "".join(
            str(trial.suggest_categorical(space.slots[i].name, choices[i]))
            for i in range(space.n_slots)
        )
        study.tell(trial, seen[design])
        if design in known:
            # Answered from memory, for free; TPE near its optimum proposes it again and
            # again, so the next trial is an unseen design drawn uniformly instead.
            unseen = [d for d in unseen if d not in known]
            draw = unseen[int(rng.integers(len(unseen)))]
            study.enqueue_trial({s.name: m for s, m in zip(space.slots, draw, strict=True)})
            forced += 1
            continue
        known.add(design)
        simulated.append(design)
        for budget in budgets:
            if len(simulated) == budget:
                best[budget] = max(simulated, key=lambda d: (seen[d], d))
    for budget in budgets:  # a space smaller than the budget: every design was tried
        best.setdefault(budget, max(simulated, key=lambda d: (seen[d], d)))
    return TpeRun(best, forced)


def _tables(
    config: AppConfig, space: DesignSpace, settings: SearchConfig
) -> tuple[list[Course], list[dict[str, float]], list[dict[str, float]], JobCounts]:
    """The held-out courses and, per course, every valid design's mean in each seed set."""
    presets = class_presets(config)
    courses = [
        (name, dataclasses.replace(presets[name], seed=test_seed(config.seed, name, index)))
        for name in config.evaluation.classes
        for index in range(1, settings.courses_per_class + 1)
    ]
    maps = [generate_height_map(terrain) for _, terrain in courses]
    designs = [str(d) for d in space.valid_designs()]
    jobs = [
        SimulationJob(terrain, height_map, design, truth_seed(config.seed, terrain.seed, seed_set))
        for seed_set in (TRUTH, SEEN)
        for (_, terrain), height_map in zip(courses, maps, strict=True)
        for design in designs
    ]
    store = open_store(
        config.evaluation.cache,
        config.evaluation.store_path().resolve(),
        "evaluation.cache_path",
    )
    pool = PoolOnDemand(lambda: make_rollout_pool(config)[0])
    counts = JobCounts()
    bar = tqdm(total=len(jobs), desc="simulating every design", unit="eval", mininterval=1.0)
    try:
        results = simulate_jobs(
            pool, store, simulator_key(config), jobs, settings.trials, bar.update, counts
        )
    finally:
        bar.close()
        pool.close()
        close_store(store)
    n = len(designs)
    means = [
        {d: r.mean for d, r in zip(designs, results[i * n : (i + 1) * n], strict=True)}
        for i in range(2 * len(courses))
    ]
    return (
        list(zip(courses, maps, strict=True)),
        means[: len(courses)],
        means[len(courses) :],
        counts,
    )


def _break_even(curve: dict[int, float], target: float) -> int | None:
    """The smallest budget whose mean regret is at most ``target`` (None: none is)."""
    return next((b for b, r in sorted(curve.items()) if r <= target), None)


def bench_search(config: AppConfig) -> dict[str, Any]:
    """The regret-against-budget table (see the module docstring) as JSON, with a plot in
    ``evaluation.output_dir``."""
    settings = config.search
    source = config.checkpoint or str(reference_checkpoint())
    selector = load_selector(source, config.logger)
    space = make_design_space(config)
    check_compatible(selector, space, config.terrain.observation, config.controller)
    budgets = sorted(set(settings.budgets))
    courses, truth, seen, counts = _tables(config, space, settings)
    designs = list(truth[0])
    # class -> method -> budget -> regrets (per cent) over courses and repeats
    regrets: dict[str, dict[str, dict[int, list[float]]]] = {}
    forced: list[float] = []  # per TPE run: the share of its simulations drawn uniformly
    for ((name, terrain), height_map), true, observed in tqdm(
        list(zip(courses, truth, seen, strict=True)), desc="searching", unit="course"
    ):
        rows = regrets.setdefault(name, {})

        def record(method: str, budget: int, pick: str) -> None:
            rows.setdefault(method, {}).setdefault(budget, []).append(100 * regret(true, pick))  # noqa: B023

        grid = observation_grid(height_map, config.terrain.observation)
        estimates = terminal_estimates(selector.network, space, grid)
        candidates = [
            Candidate(str(d), mean, selector.std(spread))
            for d, (mean, spread) in estimates.items()
            if space.is_valid(d)
        ]
        record("selector", 0, max(candidates, key=lambda c: (c.estimate, c.design)).design)
        for k in settings.verify:
            hopeful = most_hopeful(candidates, k)
            record(
                "selector+verify",
                len(hopeful),
                max(hopeful, key=lambda c: observed[c.design]).design,
            )
        record("exhaustive", len(designs), max(designs, key=lambda d: (observed[d], d)))
        for repeat in range(settings.repeats):
            seed = int(
                np.random.SeedSequence([config.seed, terrain.seed, repeat]).generate_state(1)[0]
            )
            for budget in budgets:
                record("random", budget, random_search(designs, observed, budget, seed))
            run = tpe_search(space, observed, budgets, seed)
            for budget, pick in run.best.items():
                record("tpe", budget, pick)
            forced.append(run.forced / min(max(budgets), len(designs)))
    table = {
        name: {
            method: {str(b): round(float(np.mean(v)), 3) for b, v in sorted(curve.items())}
            for method, curve in rows.items()
        }
        for name, rows in regrets.items()
    }
    spread = {
        name: {
            method: {str(b): round(float(np.std(v)), 3) for b, v in sorted(curve.items())}
            for method, curve in rows.items()
        }
        for name, rows in regrets.items()
    }
    break_even: dict[str, dict[str, int | None]] = {}
    target: dict[str, dict[str, Any]] = {}
    for name, methods in table.items():
        selector_regret = methods["selector"]["0"]
        curves = {m: {int(b): r for b, r in methods[m].items()} for m in ("random", "tpe")}
        break_even[name] = {m: _break_even(c, selector_regret) for m, c in curves.items()}
        tpe_at_100 = curves["tpe"].get(100)
        target[name] = {
            "selector": selector_regret,
            "tpe_at_100": tpe_at_100,
            "met": None if tpe_at_100 is None else selector_regret <= tpe_at_100,
        }
    plot = Path(config.evaluation.output_dir) / "search_regret.png"
    save_search_plot(table, spread, len(designs), plot)
    # The network's training cost: an episode simulates its design at most once (an invalid
    # one not at all), with the same trials as a search's simulation.
    training = selector.episodes
    amortized = {
        name: {
            m: (None if b is None or b == 0 else math.ceil(training / b))
            for m, b in per_method.items()
        }
        for name, per_method in break_even.items()
    }
    return {
        "checkpoint": selector.source,
        "space": space.name,
        "designs": len(designs),
        "courses_per_class": settings.courses_per_class,
        "repeats": settings.repeats,
        "trials": settings.trials,
        "regret_percent": table,
        "regret_std_percent": spread,
        "break_even_simulations": break_even,
        "target_selector_at_most_tpe_at_100": target,
        "training_episodes": training,
        "terrains_until_the_network_is_cheaper": amortized,
        "tpe_uniform_draw_share": round(float(np.mean(forced)), 3),
        "simulated": counts.simulated,
        "cached": counts.cached,
        "plot": str(plot),
    }
