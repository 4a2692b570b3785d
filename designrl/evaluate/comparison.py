"""The selector against exhaustive simulation: the paper's Table 1, held-out measures and
baselines. Plain Python: the pool that simulates is injected.

Seeds of test courses come from their own stream (``test_seed``), disjoint from the training
courses' (``designrl.rl.episodes.course_seed``) and from the validation courses of training
(``designrl.rl.validation``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from designrl.config.schema import EvaluationConfig, TerrainConfig
from designrl.evaluate.measures import (
    course_knowledge,
    kendall,
    mean_absolute_error,
    overlap,
    paired_bootstrap,
    regret,
    spearman,
    top_k,
    verdict,
)
from designrl.rl.episodes import EpisodePool, course_seed
from designrl.rl.simulation_jobs import JobCounts, SimulationJob, simulate_jobs, truth_seed
from designrl.rl.uncertainty import course_step, coverage, terminal_estimates
from designrl.select.sampling import sampling_tree
from designrl.select.selector import TrainedSelector
from designrl.sim.cache import NoCache, ResultStore
from designrl.sim.design import DesignSpace
from designrl.sim.simulator import SimulationResult
from designrl.sim.speed import MachineSpeed
from designrl.sim.terrain import HeightMap, generate_height_map, observation_grid

TOP = 5
MEASURES = ("overlap_top5", "spearman", "kendall", "regret_top1", "mae")
# The rankers every evaluation measures; ``noise_floor`` is the simulator against itself.
BASELINES = ("best_on_average", "hand_rule", "random")
NOISE_FLOOR = "noise_floor"
# A reference, not a baseline: each held-out course ranked by the designs' replica means over
# the class's other held-out courses. It knows the class and nothing else of the course, so
# a selector that does not beat it has learned nothing of the course beyond its class.
CLASS_CONSTANT = "class_constant"


def test_seed(run_seed: int, terrain_class: str, index: int) -> int:
    """Seeds of test courses: a stream of their own, per class."""
    tag = sum(ord(c) * 31**i for i, c in enumerate(terrain_class)) % 2**31
    return int(np.random.SeedSequence([run_seed, 2**31 + 7, tag, index]).generate_state(1)[0])


@dataclass(frozen=True)
class Simulated:
    """Exhaustive simulation of one design on one course.

    Fields: ``mean``, ``min`` and ``max`` of the distance (m) over the trials, and how
    many ``trials`` there were.
    """

    mean: float
    min: float
    max: float
    trials: int = 0

    @staticmethod
    def of(result: SimulationResult) -> Simulated:
        d = result.distances
        return Simulated(result.mean, min(d), max(d), len(d))


@dataclass(frozen=True)
class EstimatedDesign:
    """A design the sampling tree drew on a course.

    Fields: ``design`` (its name, e.g. ``wlw``); ``estimate``, the selector's estimated
    distance (m); ``count``, how many of the samples ended on it.
    """

    design: str
    estimate: float
    count: int


@dataclass(frozen=True)
class SimulatedDesign:
    """One of the simulated top designs of a Table 1 course.

    Fields: ``design``; ``mean``, ``min`` and ``max`` of its simulated distance (m).
    """

    design: str
    mean: float
    min: float
    max: float


@dataclass(frozen=True)
class DesignOutcome:
    """Estimate and simulation of one design on a Table 1 course.

    Fields: ``estimate``, the selector's terminal Q (None for a design it gave none);
    ``mean``, ``min`` and ``max`` of the simulated distance (m).
    """

    estimate: float | None
    mean: float
    min: float
    max: float
    std: float | None = None  # of the estimate, with a calibrated uncertainty model


@dataclass(frozen=True)
class Table1Row:
    """The paper's Table 1 for one terrain class: one course, estimated vs simulated top 5.

    Fields: ``terrain_class``; ``seed`` and ``max_height`` (m) of the course; ``estimated``,
    the sampling tree's top designs, most drawn first; ``simulated``, the simulated top 5,
    best first; ``overlap``, how many designs the two share; ``designs``, every valid design's
    estimate and simulation; ``invalid_samples``, samples that ended on an invalid design.
    """

    terrain_class: str
    seed: int
    max_height: float
    estimated: tuple[EstimatedDesign, ...]
    simulated: tuple[SimulatedDesign, ...]
    overlap: int
    designs: Mapping[str, DesignOutcome]
    invalid_samples: int


@dataclass(frozen=True)
class CourseMeasures:
    """The five measures of one ranker on one course (fields in ``MEASURES`` order).

    Fields: ``overlap_top5``, designs shared by the ranker's and the simulated top 5;
    ``spearman`` and ``kendall``, rank correlations of the ranker's scores with the
    simulated means; ``regret_top1``, the chosen design's shortfall relative to the
    simulated best; ``mae``, mean absolute error of the estimates (m), NaN for a ranker
    without estimates.
    """

    overlap_top5: float
    spearman: float
    kendall: float
    regret_top1: float
    mae: float


@dataclass(frozen=True)
class MeasureStats:
    """One measure over a class's held-out courses; all NaN if no course gave a finite
    value.

    Fields: ``mean``, ``std`` (population), ``min``, ``max``.
    """

    mean: float
    std: float
    min: float
    max: float


@dataclass(frozen=True)
class RankerMeasures:
    """Each of the five measures of one ranker over a class's held-out courses.

    Fields: as ``CourseMeasures``, each a ``MeasureStats``.
    """

    overlap_top5: MeasureStats
    spearman: MeasureStats
    kendall: MeasureStats
    regret_top1: MeasureStats
    mae: MeasureStats

    def measure(self, name: str) -> MeasureStats:
        """The statistics of the measure called ``name`` (one of ``MEASURES``)."""
        if name not in MEASURES:
            raise KeyError(f"no measure {name!r}; measures: {', '.join(MEASURES)}")
        stats: MeasureStats = getattr(self, name)
        return stats

    def items(self) -> list[tuple[str, MeasureStats]]:
        """(name, statistics) of every measure, in ``MEASURES`` order."""
        return [(name, self.measure(name)) for name in MEASURES]


@dataclass(frozen=True)
class PairedComparison:
    """The selector's top-1 regret minus another ranker's, paired by held-out course.

    Fields: ``other``, the other ranker; ``mean`` of the per-course differences and its 95 %
    bootstrap interval ``low``..``high`` (negative: the selector regrets less); ``courses``;
    ``verdict``: ``better`` (the interval lies below 0), ``worse`` (above 0) or ``tie``.
    """

    other: str
    mean: float
    low: float
    high: float
    courses: int
    verdict: str


@dataclass(frozen=True)
class Calibration:
    """How honest the estimates' standard deviations were on a class's held-out courses.

    Fields: ``within_1std`` and ``within_2std``, the fractions of (course, design) pairs
    whose simulated mean lies within 1 and 2 standard deviations of the estimate (a
    Gaussian error gives 0.68 and 0.95); ``pairs`` counted.
    """

    within_1std: float
    within_2std: float
    pairs: int


@dataclass(frozen=True)
class CourseKnowledge:
    """How much a class's ranking on each course owes to that course rather than to the
    class (``designrl.evaluate.measures.course_knowledge`` over the held-out courses).

    Fields: ``network``, the estimates' correlation with the truth's course x design
    interaction; ``replica``, the noise floor's (the same trials with another seed set:
    the most trial noise lets any ranker show); ``courses`` and ``designs`` counted.
    """

    network: float
    replica: float | None
    courses: int
    designs: int


@dataclass(frozen=True)
class CourseChoice:
    """What the selector chose on one held-out course and what simulation found best.

    Fields: ``terrain_class``, ``index``; ``selected`` and ``best`` designs and their
    simulated means ``selected_m`` and ``best_m`` (m)."""

    terrain_class: str
    index: int
    selected: str
    selected_m: float
    best: str
    best_m: float


@dataclass(frozen=True)
class DesignRow:
    """One design on one held-out course: the selector's estimate beside the simulation, so
    that where its error comes from (a design, a class, a course's height) can be studied
    from the report alone.

    Fields: ``terrain_class``, ``index``, ``seed`` and ``max_height`` (m) of the course;
    ``design``; ``estimate`` (m) and its ``std`` (None without an uncertainty model); the
    truth's ``mean``, ``min`` and ``max`` (m); ``replica_mean``, the same design with the
    noise floor's independent seed set (None without it)."""

    terrain_class: str
    index: int
    seed: int
    max_height: float
    design: str
    estimate: float
    std: float | None
    mean: float
    min: float
    max: float
    replica_mean: float | None


def design_rows(r: CourseResult) -> list[DesignRow]:
    """The rows of one course, in design order."""
    return [
        DesignRow(
            r.terrain_class,
            r.index,
            r.seed,
            r.max_height,
            design,
            r.estimates[design],
            r.stds[design] if r.stds is not None else None,
            sim.mean,
            sim.min,
            sim.max,
            r.replica[design].mean if r.replica is not None else None,
        )
        for design, sim in sorted(r.simulated.items())
        if design in r.estimates
    ]


@dataclass(frozen=True)
class SimulationCost:
    """How the evaluation's simulations were answered.

    Fields: ``cached`` and ``simulated`` (course, design) jobs, ``trials_simulated``,
    ``sim_seconds`` summed over the actors, and ``wall_seconds`` of the whole simulation
    phase.
    """

    cached: int
    simulated: int
    trials_simulated: int
    sim_seconds: float
    wall_seconds: float


@dataclass(frozen=True)
class EvaluationReport:
    """What ``Evaluation.run`` measured.

    Fields: ``table1``, one row per terrain class, in class order; ``classes``, per terrain
    class the measures of each ranker (``selector``, the ``BASELINES`` and, with a replica
    seed set, ``noise_floor``: the simulator ranking with other trial seeds) over its
    held-out courses; ``training_means``, each design's mean simulated distance (m) over
    the training courses (empty without any); ``per_course``, the same measures course by
    course; ``comparisons``, per class the selector against every other ranker, paired by
    course; ``truth_trials``; ``cost``, how the simulations were answered;
    ``calibration``, per class, of the estimates' standard deviations; ``choices``, the
    selector's pick on each held-out course; ``machine_speed``, how fast the machine ran
    physics when the evaluation started (cold times compare only beside it); ``designs``,
    every design on every held-out course, estimate beside truth; ``course_knowledge``, per
    class, how much of each course's own ordering of the designs the estimates know.
    """

    table1: tuple[Table1Row, ...]
    classes: Mapping[str, Mapping[str, RankerMeasures]]
    training_means: Mapping[str, float]
    per_course: Mapping[str, Mapping[str, tuple[CourseMeasures, ...]]] = field(default_factory=dict)
    comparisons: Mapping[str, tuple[PairedComparison, ...]] = field(default_factory=dict)
    truth_trials: int = 0
    cost: SimulationCost | None = None
    # Per class; empty for a checkpoint without a calibrated uncertainty model.
    calibration: Mapping[str, Calibration] = field(default_factory=dict)
    choices: tuple[CourseChoice, ...] = ()
    machine_speed: MachineSpeed | None = None
    # Every (held-out course, design): estimate, std, truth and replica.
    designs: tuple[DesignRow, ...] = ()
    # Per class with at least two held-out courses.
    course_knowledge: Mapping[str, CourseKnowledge] = field(default_factory=dict)


@dataclass(frozen=True)
class EvaluationCourse:
    """A course every design is simulated on: its class, its index within the class (0: the
    class's Table 1 course, left out of the held-out measures), the terrain it was made
    from (its seed seeds the trials) and its map; ``ship_map`` sends the map to the actors
    (a course they cannot generate from ``terrain``, such as a measured patch)."""

    terrain_class: str
    index: int
    terrain: TerrainConfig
    height_map: HeightMap
    ship_map: bool = False


@dataclass(frozen=True)
class CourseResult:
    """Everything measured on one test course."""

    terrain_class: str
    index: int
    seed: int
    max_height: float
    estimates: dict[str, float]
    sampled: tuple[EstimatedDesign, ...]
    invalid_samples: int
    simulated: dict[str, Simulated]
    # The same designs with an independent seed set (None without ``noise_floor``).
    replica: dict[str, Simulated] | None = None
    # Each estimate's standard deviation (None without a calibrated uncertainty model).
    stds: dict[str, float] | None = None

    def simulated_means(self) -> dict[str, float]:
        return {d: s.mean for d, s in self.simulated.items()}


def _calibration(results: Sequence[CourseResult]) -> Calibration:
    estimates, stds, simulated = [], [], []
    for r in results:
        assert r.stds is not None
        for design, s in r.simulated.items():
            estimates.append(r.estimates[design])
            stds.append(r.stds[design])
            simulated.append(s.mean)
    within_1, within_2 = coverage(estimates, stds, simulated)
    return Calibration(within_1, within_2, len(estimates))


def _course_knowledge(results: Sequence[CourseResult], designs: Sequence[str]) -> CourseKnowledge:
    truth = np.array([[r.simulated[d].mean for d in designs] for r in results])
    estimates = np.array([[r.estimates[d] for d in designs] for r in results])
    twins = [r.replica for r in results if r.replica is not None]
    replica = None
    if len(twins) == len(results):
        replica = course_knowledge(np.array([[t[d].mean for d in designs] for t in twins]), truth)
    return CourseKnowledge(course_knowledge(estimates, truth), replica, len(results), len(designs))


def leave_one_out_means(
    distances: Mapping[int, Mapping[str, float]],
) -> dict[int, dict[str, float]]:
    """Per course, each design's mean distance over the other courses (a course's own
    distances never enter its estimate); a course alone gets none."""
    means = {}
    for index, own in distances.items():
        others = [d for i, d in distances.items() if i != index]
        if others:
            means[index] = {
                design: float(np.mean([d[design] for d in others]))
                for design in own
                if all(design in d for d in others)
            }
    return means


def ranked_by(estimates: dict[str, float], simulated: dict[str, float]) -> CourseMeasures:
    """The measures of a ranking by ``estimates`` alone, its top design chosen."""
    order = top_k(estimates, len(estimates))
    return measures(estimates, order, order[0], simulated)


def measures(
    estimates: dict[str, float], ranking: list[str], chosen: str, simulated: dict[str, float]
) -> CourseMeasures:
    """The five measures of one course for one ranker (``estimates`` may be empty)."""
    designs = sorted(simulated)
    order = {d: -i for i, d in enumerate(ranking)}
    scores = [estimates[d] if estimates else order.get(d, -len(ranking)) for d in designs]
    means = [simulated[d] for d in designs]
    return CourseMeasures(
        overlap_top5=float(overlap(ranking[:TOP], top_k(simulated, TOP))),
        spearman=spearman(scores, means),
        kendall=kendall(scores, means),
        regret_top1=regret(simulated, chosen),
        mae=mean_absolute_error(estimates, simulated) if estimates else float("nan"),
    )


def _stats(column: np.ndarray) -> MeasureStats:
    finite = column[np.isfinite(column)]
    if finite.size == 0:
        return MeasureStats(float("nan"), float("nan"), float("nan"), float("nan"))
    return MeasureStats(
        float(finite.mean()), float(finite.std()), float(finite.min()), float(finite.max())
    )


def summarise(values: Sequence[CourseMeasures]) -> RankerMeasures:
    """Mean, standard deviation, min and max of each measure over courses."""
    column = {
        name: _stats(np.array([getattr(v, name) for v in values], dtype=np.float64))
        for name in MEASURES
    }
    return RankerMeasures(**column)


class Evaluation:
    """Compares a trained selector with exhaustive simulation on test courses.

    ``presets`` maps each terrain class of ``settings.classes`` to its preset (as
    ``terrain=<class>`` composes it, with the selector's observation grid); the
    best-on-average baseline is measured on courses of ``training_terrain``. Simulations
    go through ``store`` (a ``designrl.sim.cache.SimulationCache``, or ``NoCache``) under
    ``simulator_key``, the key of the config the pool's actors simulate with.
    """

    def __init__(
        self,
        settings: EvaluationConfig,
        presets: Mapping[str, TerrainConfig],
        training_terrain: TerrainConfig,
        selector: TrainedSelector,
        space: DesignSpace,
        pool: EpisodePool,
        *,
        seed: int,
        samples: int,
        simulator_key: str,
        store: ResultStore | None = None,
    ) -> None:
        missing = [c for c in settings.classes if c not in presets]
        if missing:
            raise ValueError(f"no terrain preset for evaluation classes {missing}")
        self.settings = settings
        self.presets = dict(presets)
        self.training_terrain = training_terrain
        self.selector = selector
        self.space = space
        self.pool = pool
        self.seed = seed
        self.samples = samples
        self.simulator_key = simulator_key
        self.store: ResultStore = store if store is not None else NoCache()
        self.valid = [str(d) for d in space.valid_designs()]

    def course(self, terrain_class: str, seed: int) -> TerrainConfig:
        """The test course of a class with this seed."""
        return replace(self.presets[terrain_class], seed=seed)

    def _select(
        self, height_map: HeightMap, terrain: TerrainConfig
    ) -> tuple[dict[str, float], dict[str, float] | None, tuple[EstimatedDesign, ...], int]:
        """(terminal Q of every valid design, their standard deviations if known, the
        sampling tree's ranking, invalid samples)."""
        grid = observation_grid(height_map, terrain.observation)
        network = self.selector.network
        both = {
            str(d): pair
            for d, pair in terminal_estimates(network, self.space, grid).items()
            if self.space.is_valid(d)
        }
        estimates = {d: mean for d, (mean, _) in both.items()}
        model = self.selector.uncertainty
        step = course_step(grid)
        stds = {d: model.std(spread, step) for d, (_, spread) in both.items()} if model else None
        ranked, invalid = sampling_tree(
            network,
            self.space,
            grid,
            self.samples,
            rng=np.random.default_rng(self.seed),
        )
        sampled = tuple(EstimatedDesign(str(r.design), r.estimate, r.count) for r in ranked)
        return estimates, stds, sampled, invalid

    def _jobs(self, course: EvaluationCourse, seed_set: int) -> list[SimulationJob]:
        seed = truth_seed(self.seed, course.terrain.seed, seed_set)
        return [
            SimulationJob(course.terrain, course.height_map, d, seed, ship_map=course.ship_map)
            for d in self.valid
        ]

    def test_courses(self) -> list[EvaluationCourse]:
        """The generated test courses: ``terrains_per_class`` held out per class, after
        each class's Table 1 course (index 0)."""
        courses = []
        for terrain_class in self.settings.classes:
            for index in range(self.settings.terrains_per_class + 1):
                terrain = self.course(terrain_class, test_seed(self.seed, terrain_class, index))
                courses.append(
                    EvaluationCourse(terrain_class, index, terrain, generate_height_map(terrain))
                )
        return courses

    def run(
        self,
        progress: Callable[[int], None] | None = None,
        on_total: Callable[[int], None] | None = None,
        courses: Sequence[EvaluationCourse] | None = None,
    ) -> EvaluationReport:
        """Simulate every valid design on every test course (``test_courses`` unless given)
        and training course (from the store where it holds them), then measure the
        selector and the baselines against the simulations."""
        cfg = self.settings
        courses = list(courses) if courses is not None else self.test_courses()
        training = []
        for i in range(cfg.train_terrains):
            terrain = replace(self.training_terrain, seed=course_seed(self.seed, i))
            training.append(EvaluationCourse("training", i, terrain, generate_height_map(terrain)))
        truth = [job for course in courses for job in self._jobs(course, 0)]
        replica = (
            [job for course in courses for job in self._jobs(course, 1)] if cfg.noise_floor else []
        )
        train_jobs = [job for course in training for job in self._jobs(course, 0)]
        jobs = truth + replica + train_jobs
        if on_total:
            on_total(len(jobs))
        counts = JobCounts()
        started = time.perf_counter()
        simulated = [
            Simulated.of(r)
            for r in simulate_jobs(
                self.pool, self.store, self.simulator_key, jobs, cfg.truth_trials, progress, counts
            )
        ]
        cost = SimulationCost(
            counts.cached,
            counts.simulated,
            counts.trials_simulated,
            counts.sim_seconds,
            time.perf_counter() - started,
        )
        n = len(self.valid)
        results = []
        for c, course in enumerate(courses):
            estimates, stds, sampled, invalid = self._select(course.height_map, course.terrain)
            sims = dict(zip(self.valid, simulated[c * n : (c + 1) * n], strict=True))
            twin = None
            if replica:
                at = len(truth) + c * n
                twin = dict(zip(self.valid, simulated[at : at + n], strict=True))
            results.append(
                CourseResult(
                    course.terrain_class,
                    course.index,
                    course.terrain.seed,
                    course.height_map.max_height,
                    estimates,
                    sampled,
                    invalid,
                    sims,
                    twin,
                    stds,
                )
            )
        offset = len(truth) + len(replica)
        training_means = (
            {
                d: float(
                    np.mean([simulated[offset + t * n + i].mean for t in range(len(training))])
                )
                for i, d in enumerate(self.valid)
            }
            if training
            else {}
        )
        return self._report(results, training_means, cost)

    def _report(
        self,
        results: list[CourseResult],
        training_means: dict[str, float],
        cost: SimulationCost | None = None,
    ) -> EvaluationReport:
        """Table 1 from each class's first course; the selector's and the baselines'
        measures over the others, and the selector against each of them, paired by course."""
        cfg = self.settings
        rng = np.random.default_rng(self.seed)
        by_average = sorted(training_means, key=lambda d: -training_means[d]) or self.valid
        table1: list[Table1Row] = []
        classes: dict[str, dict[str, RankerMeasures]] = {}
        per_course: dict[str, dict[str, tuple[CourseMeasures, ...]]] = {}
        comparisons: dict[str, tuple[PairedComparison, ...]] = {}
        calibration: dict[str, Calibration] = {}
        choices: list[CourseChoice] = []
        knowledge: dict[str, CourseKnowledge] = {}
        for terrain_class in cfg.classes:
            rows: dict[str, list[CourseMeasures]] = {
                "selector": [],
                "random": [],
                "best_on_average": [],
                "hand_rule": [],
                CLASS_CONSTANT: [],
                NOISE_FLOOR: [],
            }
            held_out = [r for r in results if r.terrain_class == terrain_class and r.index > 0]
            # Each held-out course's replica means: the noise floor's ranking, and the
            # class constant's material.
            twins = {
                r.index: {d: s.mean for d, s in r.replica.items()}
                for r in held_out
                if r.replica is not None
            }
            constants = leave_one_out_means(twins)
            for r in (r for r in results if r.terrain_class == terrain_class):
                sims = r.simulated_means()
                ranking = [s.design for s in r.sampled]
                chosen = ranking[0] if ranking else max(r.estimates, key=r.estimates.__getitem__)
                if r.index == 0:
                    table1.append(self._table1_row(r))
                    continue
                rows["selector"].append(measures(r.estimates, ranking, chosen, sims))
                best = top_k(sims, 1)[0]
                choices.append(
                    CourseChoice(terrain_class, r.index, chosen, sims[chosen], best, sims[best])
                )
                shuffled = list(rng.permutation(self.valid))
                rows["random"].append(measures({}, shuffled, shuffled[0], sims))
                rows["best_on_average"].append(
                    measures(training_means, by_average, by_average[0], sims)
                )
                rule = self._hand_rule(r.max_height)
                rows["hand_rule"].append(measures({}, rule, rule[0], sims))
                if r.index in twins:
                    rows[NOISE_FLOOR].append(ranked_by(twins[r.index], sims))
                if r.index in constants:
                    rows[CLASS_CONSTANT].append(ranked_by(constants[r.index], sims))
            kept = {name: values for name, values in rows.items() if values}
            classes[terrain_class] = {name: summarise(values) for name, values in kept.items()}
            per_course[terrain_class] = {name: tuple(values) for name, values in kept.items()}
            comparisons[terrain_class] = self._compare(kept, rng)
            if held_out and all(r.stds is not None for r in held_out):
                calibration[terrain_class] = _calibration(held_out)
            if len(held_out) >= 2:
                knowledge[terrain_class] = _course_knowledge(held_out, self.valid)
        held_out_rows = [row for r in results if r.index > 0 for row in design_rows(r)]
        return EvaluationReport(
            tuple(table1),
            classes,
            training_means,
            per_course,
            comparisons,
            cfg.truth_trials,
            cost,
            calibration,
            tuple(choices),
            designs=tuple(held_out_rows),
            course_knowledge=knowledge,
        )

    def _compare(
        self, rows: Mapping[str, Sequence[CourseMeasures]], rng: np.random.Generator
    ) -> tuple[PairedComparison, ...]:
        """The selector's regret minus each other ranker's, with a bootstrap interval."""
        if "selector" not in rows:
            return ()
        mine = np.array([m.regret_top1 for m in rows["selector"]])
        found = []
        for other in (*BASELINES, CLASS_CONSTANT, NOISE_FLOOR):
            if other not in rows:
                continue
            theirs = np.array([m.regret_top1 for m in rows[other]])
            mean, low, high = paired_bootstrap(mine - theirs, self.settings.bootstrap, rng)
            found.append(PairedComparison(other, mean, low, high, len(mine), verdict(low, high)))
        return tuple(found)

    def _hand_rule(self, max_height: float) -> list[str]:
        """Wheels below the threshold, legs above; designs ordered by how well they match."""
        wanted = "w" if max_height < self.settings.hand_rule_height else "l"
        return sorted(self.valid, key=lambda d: (-d.count(wanted), d))

    def _table1_row(self, r: CourseResult) -> Table1Row:
        """Table 1 of a class's first course: the sampled top 5 beside the simulated one."""
        sims = r.simulated_means()
        simulated_top = top_k(sims, TOP)
        estimated = r.sampled[:TOP]
        return Table1Row(
            terrain_class=r.terrain_class,
            seed=r.seed,
            max_height=r.max_height,
            estimated=estimated,
            simulated=tuple(
                SimulatedDesign(d, r.simulated[d].mean, r.simulated[d].min, r.simulated[d].max)
                for d in simulated_top
            ),
            overlap=overlap([e.design for e in estimated], simulated_top),
            designs={
                d: DesignOutcome(
                    r.estimates.get(d),
                    s.mean,
                    s.min,
                    s.max,
                    r.stds.get(d) if r.stds is not None else None,
                )
                for d, s in r.simulated.items()
            },
            invalid_samples=r.invalid_samples,
        )
