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
- The selector: its top estimate over every valid design (0 simulations), the sampling
  tree's top design at each ``search.samples`` M (the paper's way, which may sample
  invalid designs), and ``verify=K`` (the K most hopeful designs simulated, the best of
  them picked).
- Exhaustive: the best of seed set 1 over every design, judged by seed set 0: what a
  search with unlimited budget reaches, the noise floor of the truth itself.

Regret is ``(best true mean - true mean of the pick) / best true mean``, in per cent. Per
class and method: the mean over courses and search seeds. The break-even is the smallest
budget at which a search's mean regret is at most the selector's.

On ``search.best_known_courses_per_class`` further courses per class nothing is simulated
whole: a TPE search of ``search.best_known_budget`` simulations on the truth's seeds finds
the "best known" design, and the selector's picks are judged against it (simulated with the
same seeds when the search did not try them). That regret is a different measure from the
exhaustive one: the best known may miss the best design (regret too low, even negative),
and as the maximum of noisy means it is biased upward (regret too high).
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from designrl.apps.evaluation_run import held_out_courses
from designrl.config.schema import AppConfig, SearchConfig, TerrainConfig
from designrl.evaluate.measures import regret
from designrl.evaluate.plots import save_search_plot
from designrl.rl.rollouts import PoolOnDemand, make_rollout_pool
from designrl.rl.simulation_jobs import JobCounts, SimulationJob, simulate_jobs, truth_seed
from designrl.rl.uncertainty import course_step, terminal_estimates
from designrl.select.reference import checkpoint_or_reference
from designrl.select.sampling import sampling_tree
from designrl.select.selector import TrainedSelector, check_compatible, load_selector
from designrl.select.verify import Candidate, most_hopeful
from designrl.sim.cache import close_store, open_store, simulator_key
from designrl.sim.design import DesignSpace
from designrl.sim.factory import make_design_space
from designrl.sim.terrain import HeightMap, generate_height_map, observation_grid

TRUTH, SEEN = 0, 1  # seed sets: the ground truth, and what searches simulate
# The regret (per cent) of a selection that gave no answer (every sample invalid).
NO_PICK = 100.0
# Proposals of the best-known search simulated together: fixed, so the best known design
# does not depend on the machine's actor count.
BEST_KNOWN_BATCH = 4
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
    seen: dict[str, float]  # every design it simulated, and what the simulation said


def tpe_search(
    space: DesignSpace,
    simulate: Callable[[list[str]], list[float]],
    budgets: Sequence[int],
    seed: int,
    batch: int = 1,
    multivariate: bool = True,
) -> TpeRun:
    """Optuna's TPE over the slots, maximizing what ``simulate`` answers for a list of
    designs: the best design found within each budget of distinct simulations (one run; a
    smaller budget is its beginning). ``batch`` proposals are simulated together (one per
    actor); TPE treats the ones still running as unknown. ``multivariate``: one joint model
    of the slots (``search.tpe_multivariate``) rather than one per slot."""
    if batch < 1 or not budgets:
        raise ValueError(f"tpe_search: batch={batch} and budgets={list(budgets)} must be positive")
    import optuna  # the sweeper's dependency; imported here, it takes a second

    optuna.logging.set_verbosity(logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    sampler = optuna.samplers.TPESampler(seed=seed, multivariate=multivariate)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    choices = [
        [m for m in space.modules if i not in space.required or m != space.empty_module]
        for i in range(space.n_slots)
    ]
    valid = [str(d) for d in space.valid_designs()]
    limit = min(max(budgets), len(valid))
    seen: dict[str, float] = {}
    simulated: list[str] = []  # distinct designs, in the order they were simulated
    best: dict[int, str] = {}
    rng = np.random.default_rng(seed)
    forced = 0
    while len(simulated) < limit:
        proposals: list[tuple[Any, str]] = []  # trials waiting for this batch's simulations
        fresh: list[str] = []  # the batch: distinct designs never simulated
        while len(fresh) < min(batch, limit - len(simulated)):
            trial = study.ask()
            design = "".join(
                str(trial.suggest_categorical(space.slots[i].name, choices[i]))
                for i in range(space.n_slots)
            )
            if design in seen:
                study.tell(trial, seen[design])  # a repeat, answered from memory for free
            elif design in fresh:
                proposals.append((trial, design))  # a repeat, answered with the batch
            else:
                proposals.append((trial, design))
                fresh.append(design)
                continue
            # TPE near its optimum proposes the same design again and again: the next
            # trial is an unseen design drawn uniformly instead.
            unseen = [d for d in valid if d not in seen and d not in fresh]
            draw = unseen[int(rng.integers(len(unseen)))]
            study.enqueue_trial({s.name: m for s, m in zip(space.slots, draw, strict=True)})
            forced += 1
        seen.update(zip(fresh, simulate(fresh), strict=True))
        for trial, design in proposals:
            study.tell(trial, seen[design])
        for design in fresh:
            simulated.append(design)
            for budget in budgets:
                if len(simulated) == budget:
                    best[budget] = max(simulated, key=lambda d: (seen[d], d))
    for budget in budgets:  # a space smaller than the budget: every design was tried
        best.setdefault(budget, max(simulated, key=lambda d: (seen[d], d)))
    return TpeRun(best, forced, seen)


class _Simulations:
    """Simulations of designs on held-out courses through the actor pool (started on first
    use) and ``evaluate``'s cache, with the trials of ``search.trials``."""

    def __init__(self, config: AppConfig) -> None:
        self.config = config
        self.store = open_store(
            config.evaluation.cache,
            config.evaluation.store_path().resolve(),
            "evaluation.cache_path",
        )
        self.pool = PoolOnDemand(lambda: make_rollout_pool(config)[0])
        self.key = simulator_key(config)
        self.counts = JobCounts()

    def means(self, jobs: list[SimulationJob], bar: tqdm | None = None) -> list[float]:
        update = bar.update if bar is not None else None
        results = simulate_jobs(
            self.pool, self.store, self.key, jobs, self.config.search.trials, update, self.counts
        )
        return [r.mean for r in results]

    def close(self) -> None:
        self.pool.close()
        close_store(self.store)


def _courses(config: AppConfig, first: int, count: int) -> list[Course]:
    """Held-out courses ``first`` .. ``first + count - 1`` of every class."""
    courses = held_out_courses(config, count, first)
    return [(course, generate_height_map(course[1])) for course in courses]


def _jobs(course: Course, designs: Sequence[str], seed: int, seed_set: int) -> list[SimulationJob]:
    (_, terrain), height_map = course
    trial_seed = truth_seed(seed, terrain.seed, seed_set)
    return [SimulationJob(terrain, height_map, d, trial_seed) for d in designs]


def _tables(
    config: AppConfig, space: DesignSpace, sims: _Simulations, courses: list[Course]
) -> tuple[list[dict[str, float]], list[dict[str, float]]]:
    """Per course, every valid design's mean in each seed set (truth, seen)."""
    designs = [str(d) for d in space.valid_designs()]
    jobs = [
        job
        for seed_set in (TRUTH, SEEN)
        for course in courses
        for job in _jobs(course, designs, config.seed, seed_set)
    ]
    with tqdm(total=len(jobs), desc="simulating every design", unit="eval", mininterval=1.0) as bar:
        results = sims.means(jobs, bar)
    n = len(designs)
    means = [
        dict(zip(designs, results[i * n : (i + 1) * n], strict=True))
        for i in range(2 * len(courses))
    ]
    return means[: len(courses)], means[len(courses) :]


def _best_known(
    config: AppConfig,
    space: DesignSpace,
    sims: _Simulations,
    course: Course,
    picks: dict[str, str | None],
) -> dict[str, float]:
    """On a course too costly to simulate whole: a TPE search of ``search.best_known_budget``
    simulations of the truth's seeds finds the best known design; each pick's regret
    against it, per cent (negative: the pick beat the search)."""
    settings = config.search

    def simulate(designs: list[str]) -> list[float]:
        return sims.means(_jobs(course, designs, config.seed, TRUTH))

    search = tpe_search(
        space,
        simulate,
        [settings.best_known_budget],
        course[0][1].seed,
        batch=BEST_KNOWN_BATCH,
        multivariate=settings.tpe_multivariate,
    )
    truth = dict(search.seen)
    missing = sorted({p for p in picks.values() if p is not None and p not in truth})
    truth.update(zip(missing, simulate(missing), strict=True))
    # Judged as the exhaustive table's picks are, with the search's designs as the table.
    known = {**truth, **search.seen}
    return {
        method: NO_PICK if pick is None else round(100 * regret(known, pick), 3)
        for method, pick in picks.items()
    }


def _selector_picks(
    selector: TrainedSelector,
    space: DesignSpace,
    grid: np.ndarray,
    settings: SearchConfig,
    seed: int,
) -> tuple[list[Candidate], dict[str, str | None], dict[int, float]]:
    """Every valid design's estimate; the selector's picks at 0 simulations (its top
    estimate, the sampling tree's top design per M: None when every sample was invalid);
    and per M the share of invalid samples."""
    estimates = terminal_estimates(selector.network, space, grid)
    step = course_step(grid)
    candidates = [
        Candidate(str(d), mean, selector.std(spread, step))
        for d, (mean, spread) in estimates.items()
        if space.is_valid(d)
    ]
    picks: dict[str, str | None] = {
        "selector": max(candidates, key=lambda c: (c.estimate, c.design)).design
    }
    invalid: dict[int, float] = {}
    for m in settings.samples:
        ranked, bad = sampling_tree(
            selector.network, space, grid, m, rng=np.random.default_rng(seed)
        )
        invalid[m] = bad / m
        picks[f"sampling_tree_M{m}"] = str(ranked[0].design) if ranked else None
    return candidates, picks, invalid


def _break_even(curve: dict[int, float], target: float) -> int | None:
    """The smallest budget whose mean regret is at most ``target`` (None: none is)."""
    return next((b for b, r in sorted(curve.items()) if r <= target), None)


def bench_search(config: AppConfig) -> dict[str, Any]:
    """The regret-against-budget table (see the module docstring) as JSON, with a plot in
    ``evaluation.output_dir``."""
    settings = config.search
    source = checkpoint_or_reference(config)
    selector = load_selector(source, config.logger)
    space = make_design_space(config)
    check_compatible(selector, space, config.terrain.observation, config.controller)
    budgets = sorted(set(settings.budgets))
    courses = _courses(config, 1, settings.courses_per_class)
    more = _courses(config, settings.courses_per_class + 1, settings.best_known_courses_per_class)
    sims = _Simulations(config)
    try:
        truth, seen = _tables(config, space, sims, courses)
        best_known: dict[str, dict[str, list[float]]] = {}
        for course in tqdm(more, desc="best known (TPE on the truth)", unit="course"):
            grid = observation_grid(course[1], config.terrain.observation)
            _, picks, _ = _selector_picks(selector, space, grid, settings, course[0][1].seed)
            per_method = best_known.setdefault(course[0][0], {})
            for method, value in _best_known(config, space, sims, course, picks).items():
                per_method.setdefault(method, []).append(value)
    finally:
        sims.close()
    counts = sims.counts
    designs = list(truth[0])
    # class -> method -> budget -> regrets (per cent) over courses and repeats
    regrets: dict[str, dict[str, dict[int, list[float]]]] = {}
    forced: list[float] = []  # per TPE run: the share of its simulations drawn uniformly
    invalid_share: dict[int, list[float]] = {}  # per M: the share of invalid samples
    for ((name, terrain), height_map), true, observed in tqdm(
        list(zip(courses, truth, seen, strict=True)), desc="searching", unit="course"
    ):
        rows = regrets.setdefault(name, {})

        def record(method: str, budget: int, pick: str) -> None:
            rows.setdefault(method, {}).setdefault(budget, []).append(100 * regret(true, pick))  # noqa: B023

        grid = observation_grid(height_map, config.terrain.observation)
        candidates, picks, invalid = _selector_picks(selector, space, grid, settings, terrain.seed)
        for method, pick in picks.items():
            if pick is None:  # every sample invalid: no answer
                rows.setdefault(method, {}).setdefault(0, []).append(NO_PICK)
            else:
                record(method, 0, pick)
        for m, share in invalid.items():
            invalid_share.setdefault(m, []).append(share)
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
            run = tpe_search(
                space,
                lambda ds: [observed[d] for d in ds],  # noqa: B023
                budgets,
                seed,
                multivariate=settings.tpe_multivariate,
            )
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
    plot = (Path(config.evaluation.output_dir) / "search_regret.png").resolve()
    save_search_plot(table, spread, len(designs), plot)
    # The network's training cost in trials: an episode simulates its design at most once
    # (an invalid one not at all) with sim.trials trials (this config's: run the bench with
    # the training's); a search's simulation has search.trials. Unknown (None) for a
    # checkpoint that does not count its episodes.
    training_trials = selector.episodes * config.sim.trials
    amortized = {
        name: {
            m: None
            if b is None or b == 0 or training_trials == 0
            else math.ceil(training_trials / (b * settings.trials))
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
        "best_known": {
            "courses_per_class": settings.best_known_courses_per_class,
            "search_simulations": settings.best_known_budget,
            "regret_percent": {
                name: {m: round(float(np.mean(v)), 3) for m, v in rows.items()}
                for name, rows in best_known.items()
            },
        },
        "break_even_simulations": break_even,
        "target_selector_at_most_tpe_at_100": target,
        "training_episodes": selector.episodes,
        "training_trials": training_trials,
        "terrains_until_the_network_is_cheaper": amortized,
        "tpe_multivariate": settings.tpe_multivariate,
        "tpe_uniform_draw_share": round(float(np.mean(forced)), 3),
        "sampling_tree_invalid_share": {
            str(m): round(float(np.mean(v)), 3) for m, v in invalid_share.items()
        },
        "simulated": counts.simulated,
        "cached": counts.cached,
        "plot": str(plot),
    }
