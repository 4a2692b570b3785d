"""TorchRL's prioritized replay as the oracle for ours: the sampling distribution and the
importance weights, compared statistically on the same items and TD errors (seeded, seconds).

TorchRL's ``PrioritizedSampler`` (inside ``TensorDictPrioritizedReplayBuffer``) stores
``(|delta| + eps) ** alpha`` as ours does, and normalises its weights by the smallest priority
in the whole buffer, ``(p_i / p_min) ** -beta`` (``torchrl/data/replay_buffers/samplers/
prioritized.py``, ``sample``), which is ours, ``(N P(i)) ** -beta / (N P_min) ** -beta``:
N and the total cancel. So the weights compare directly; only the dtype differs (its trees
are float32, ours float64).

Every test runs twice: on TorchRL's compiled segment trees, and on exact trees (below) that
give TorchRL's sampler the same four operations from plain cumulative sums. The compiled
trees of the torchrl wheels on the package index are built against another torch than this
project's, and where they do not load that run is skipped with the loader's reason; the exact
run still puts TorchRL's own sampling and weighting code against ours.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import torch

from designrl.rl.replay import PrioritizedReplay, Transition

torchrl = pytest.importorskip("torchrl")
from tensordict import TensorDict  # noqa: E402  (after torchrl is known to be there)
from torchrl.data import LazyTensorStorage, TensorDictPrioritizedReplayBuffer  # noqa: E402
from torchrl.data.replay_buffers.samplers import prioritized  # noqa: E402

ITEMS = 3000  # 1000 episodes of 3 transitions
ALPHA = 0.6
EPSILON = 1e-3
BATCH = 256
BATCHES = 1200  # 307,200 draws per buffer: every item's expected count is above 10
SIGNIFICANCE = 1e-3
Z_SIGNIFICANCE = 3.0902  # the standard normal's 1 - 1e-3 quantile


class ExactSumTree:
    """TorchRL's ``SumSegmentTree`` interface on a plain float64 array: ``scan_lower_bound``
    is the first index whose prefix sum is not less than the value, as in its C++."""

    def __init__(self, size: int) -> None:
        self.values = np.zeros(size)

    def __len__(self) -> int:
        return len(self.values)

    def __getitem__(self, index: Any) -> torch.Tensor:
        return torch.from_numpy(np.atleast_1d(self.values[np.asarray(index)]))

    def __setitem__(self, index: Any, value: Any) -> None:
        self.values[np.asarray(index)] = np.asarray(value, dtype=np.float64)

    def query(self, start: int, stop: int) -> float:
        return float(self.values[start:stop].sum())

    def scan_lower_bound(self, mass: Any) -> torch.Tensor:
        prefix = np.cumsum(self.values)
        return torch.from_numpy(np.searchsorted(prefix, np.asarray(mass), side="left"))


class ExactMinTree(ExactSumTree):
    """TorchRL's ``MinSegmentTree`` interface: the smallest value over a range."""

    def __init__(self, size: int) -> None:
        self.values = np.full(size, np.finfo(np.float64).max)

    def query(self, start: int, stop: int) -> float:
        return float(self.values[start:stop].min())


def _compiled_trees_problem() -> str | None:
    if prioritized.SumSegmentTreeFp32 is not None:
        return None
    try:
        importlib.import_module("torchrl._torchrl")
    except ImportError as error:
        reason = str(error)[:160]
    else:
        reason = "torchrl._torchrl has no SumSegmentTreeFp32"
    return (
        f"torchrl {torchrl.__version__}'s compiled segment trees do not load with torch "
        f"{torch.__version__}: {reason}"
    )


@pytest.fixture(params=["compiled trees", "exact trees"])
def trees(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    if request.param == "compiled trees":
        problem = _compiled_trees_problem()
        if problem:
            pytest.skip(problem)
    else:
        for name, tree in [("Sum", ExactSumTree), ("Min", ExactMinTree)]:
            for precision in ("Fp32", "Fp64"):
                monkeypatch.setattr(prioritized, f"{name}SegmentTree{precision}", tree)
    return str(request.param)


Buffers = tuple[PrioritizedReplay, Any]


def _buffers(td_errors: np.ndarray, beta: float, capacity: int = ITEMS) -> Buffers:
    """Ours and TorchRL's, each holding ``len(td_errors)`` items with those TD errors."""
    n = len(td_errors)
    ours = PrioritizedReplay(capacity, (2, 2), 3, ALPHA, EPSILON, seed=0)
    ours.add(
        [
            Transition(
                np.full((2, 2), i // 3, np.float32),
                np.zeros(3, np.float32),
                i % 3,
                0.0,
                np.ones(3, np.float32),
                i % 3 == 2,
                i // 3,
            )
            for i in range(n)
        ]
    )
    ours.update_priorities(np.arange(n), td_errors)
    theirs = TensorDictPrioritizedReplayBuffer(
        alpha=ALPHA,
        beta=beta,
        eps=EPSILON,
        storage=LazyTensorStorage(capacity),
        generator=torch.Generator().manual_seed(0),
    )
    theirs.extend(TensorDict({"item": torch.arange(n)}, batch_size=[n]))
    theirs.update_priority(torch.arange(n), _priority(td_errors))
    return ours, theirs


def _priority(td_errors: np.ndarray) -> torch.Tensor:
    """TorchRL adds eps and raises to alpha itself: it takes |TD error|, in its tree's dtype."""
    return torch.from_numpy(np.abs(td_errors).astype(np.float32))


def _td_errors(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.asarray(rng.uniform(0.05, 3.0, ITEMS) * rng.choice([-1.0, 1.0], ITEMS))


def _exact_probabilities(td_errors: np.ndarray, alpha: float = ALPHA) -> np.ndarray:
    priorities = (np.abs(td_errors) + EPSILON) ** alpha
    return np.asarray(priorities / priorities.sum())


def _torchrl_probabilities(theirs: Any, n: int) -> np.ndarray:
    sampler = theirs.sampler
    leaves = np.asarray(sampler._sum_tree[torch.arange(n)], dtype=np.float64)
    return np.asarray(leaves / leaves.sum())


def _chi_square(counts: np.ndarray, probabilities: np.ndarray) -> float:
    expected = counts.sum() * probabilities
    return float(((counts - expected) ** 2 / expected).sum())


def _chi_square_critical(degrees: int) -> float:
    """Upper 1e-3 quantile of chi-square (Wilson and Hilferty, 1931; 0.1 % off at 3000)."""
    spread = 2 / (9 * degrees)
    return degrees * (1 - spread + Z_SIGNIFICANCE * math.sqrt(spread)) ** 3


def _total_variation_bound(categories: int, draws: int) -> float:
    """TV(empirical, true) exceeds this with probability below 1e-3: E||p^ - p||_1 is at most
    sqrt(k / M) (Cauchy-Schwarz), and McDiarmid adds sqrt(2 ln(1 / 1e-3) / M)."""
    return 0.5 * (math.sqrt(categories / draws) + math.sqrt(2 * math.log(1 / SIGNIFICANCE) / draws))


def _draws(sample: Callable[[], np.ndarray]) -> np.ndarray:
    return np.bincount(np.concatenate([sample() for _ in range(BATCHES)]), minlength=ITEMS)


def test_both_store_the_same_sampling_probabilities(trees: str) -> None:
    td_errors = _td_errors(0)
    ours, theirs = _buffers(td_errors, beta=0.4)
    exact = _exact_probabilities(td_errors)
    np.testing.assert_allclose(ours.probabilities(), exact, rtol=1e-9)
    np.testing.assert_allclose(_torchrl_probabilities(theirs, ITEMS), exact, rtol=2e-6)


def test_sampled_frequencies_follow_both_exact_distributions(trees: str) -> None:
    td_errors = _td_errors(1)
    ours, theirs = _buffers(td_errors, beta=0.4)
    counts = {
        "ours": _draws(lambda: ours.sample(BATCH, 0.4).indices),
        "torchrl": _draws(lambda: theirs.sample(BATCH)["index"].numpy()),
    }
    exact = {"ours": ours.probabilities(), "torchrl": _torchrl_probabilities(theirs, ITEMS)}
    critical = _chi_square_critical(ITEMS - 1)
    tv_bound = _total_variation_bound(ITEMS, BATCH * BATCHES)
    for sampler, observed in counts.items():
        frequencies = observed / observed.sum()
        for model, probabilities in exact.items():
            chi2 = _chi_square(observed, probabilities)
            assert chi2 < critical, f"{sampler}'s draws vs {model}'s P(i): chi2 {chi2:.0f}"
            tv = 0.5 * np.abs(frequencies - probabilities).sum()
            assert tv < tv_bound, f"{sampler}'s draws vs {model}'s P(i): TV {tv:.4f}"
        # The same test has the power to see a wrong exponent (alpha 0.7 for 0.6).
        wrong = _chi_square(observed, _exact_probabilities(td_errors, alpha=0.7))
        assert wrong > critical, f"{sampler}'s draws not told from alpha 0.7: chi2 {wrong:.0f}"
    # Two-sample: the two count vectors come from one distribution (chi-square homogeneity).
    pooled = (counts["ours"] + counts["torchrl"]) / (2 * BATCH * BATCHES)
    homogeneity = _chi_square(counts["ours"], pooled) + _chi_square(counts["torchrl"], pooled)
    assert homogeneity < critical


@pytest.mark.parametrize("beta", [0.4, 1.0])
def test_importance_weights_agree_for_the_same_indices(trees: str, beta: float) -> None:
    td_errors = _td_errors(2)
    ours, theirs = _buffers(td_errors, beta=beta)
    rng = np.random.default_rng(3)
    for _ in range(2):
        weights: dict[str, dict[int, float]] = {"ours": {}, "torchrl": {}}
        for _ in range(40):
            batch = ours.sample(BATCH, beta)
            weights["ours"].update(zip(batch.indices.tolist(), batch.weights.tolist(), strict=True))
            drawn = theirs.sample(BATCH)
            pairs = zip(drawn["index"].tolist(), drawn["priority_weight"].tolist(), strict=True)
            weights["torchrl"].update(pairs)
        priorities = (np.abs(td_errors) + EPSILON) ** ALPHA
        expected = (priorities / priorities.min()) ** -beta
        for name, drawn_weights in weights.items():
            indices = np.array(list(drawn_weights))
            values = np.array(list(drawn_weights.values()))
            np.testing.assert_allclose(values, expected[indices], rtol=2e-6, err_msg=name)
        common = sorted(set(weights["ours"]) & set(weights["torchrl"]))
        assert len(common) > 1000
        np.testing.assert_allclose(
            [weights["ours"][i] for i in common], [weights["torchrl"][i] for i in common], rtol=3e-6
        )
        # The same update to both, with a new smallest priority: the normaliser moves.
        changed = rng.choice(ITEMS, 500, replace=False)
        td_errors = td_errors.copy()
        td_errors[changed] = rng.uniform(0.0, 3.0, 500)
        td_errors[changed[0]] = 0.0
        ours.update_priorities(changed, td_errors[changed])
        theirs.update_priority(torch.from_numpy(changed), _priority(td_errors[changed]))


def test_new_items_enter_at_the_largest_priority_in_both(trees: str) -> None:
    td_errors = _td_errors(4)
    ours, theirs = _buffers(td_errors, beta=0.4, capacity=ITEMS + 300)
    ours.add(
        [
            Transition(
                np.zeros((2, 2), np.float32),
                np.zeros(3, np.float32),
                0,
                0.0,
                np.ones(3, np.float32),
                True,
                ITEMS + i,
            )
            for i in range(300)
        ]
    )
    theirs.extend(TensorDict({"item": torch.arange(ITEMS, ITEMS + 300)}, batch_size=[300]))
    largest = (np.abs(td_errors).max() + EPSILON) ** ALPHA
    np.testing.assert_allclose(ours.tree.leaves()[ITEMS:], largest, rtol=1e-9)
    np.testing.assert_allclose(
        _torchrl_probabilities(theirs, ITEMS + 300), ours.probabilities(), rtol=2e-6
    )
