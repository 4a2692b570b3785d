from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from designrl.evaluate.comparison import leave_one_out_means
from designrl.evaluate.measures import (
    average_ranks,
    course_knowledge,
    interaction,
    kendall,
    mean_absolute_error,
    overlap,
    regret,
    spearman,
    top_k,
)


def test_top_k_and_overlap() -> None:
    scores = {"a": 3.0, "b": 5.0, "c": 1.0, "d": 5.0}
    assert top_k(scores, 2) == ["b", "d"]
    assert top_k(scores, 3) == ["b", "d", "a"]
    assert overlap(["a", "b", "c"], ["c", "a", "x"]) == 2


def test_average_ranks_share_ties() -> None:
    assert average_ranks([10, 20, 20, 5]).tolist() == [2.0, 3.5, 3.5, 1.0]


def test_spearman_by_hand() -> None:
    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    # ranks (1,2,3,4) vs (1,3,2,4): d^2 sum = 2, rho = 1 - 6*2/(4*15) = 0.8
    assert spearman([1, 2, 3, 4], [1, 3, 2, 4]) == pytest.approx(0.8)
    assert spearman([1, 1, 1], [1, 2, 3]) == 0.0


def test_kendall_by_hand() -> None:
    # pairs of (1,2,3,4) vs (1,3,2,4): 5 concordant, 1 discordant -> (5-1)/6
    assert kendall([1, 2, 3, 4], [1, 3, 2, 4]) == pytest.approx(4 / 6)
    assert kendall([1, 2, 3], [3, 2, 1]) == pytest.approx(-1.0)
    # tau-b with a tie in x: x=(1,1,2), y=(1,2,3): pairs (0,1) tied in x;
    # concordant 2, discordant 0; n_x = 2, n_y = 3 -> 2/sqrt(6)
    assert kendall([1, 1, 2], [1, 2, 3]) == pytest.approx(2 / 6**0.5)


def test_regret_and_mae_by_hand() -> None:
    simulated = {"www": 10.0, "lll": 8.0, "wll": 5.0}
    assert regret(simulated, "www") == 0.0
    assert regret(simulated, "lll") == pytest.approx(0.2)
    assert regret(simulated, "wll") == pytest.approx(0.5)
    assert regret({"a": -1.0, "b": -2.0}, "b") == 1.0
    assert mean_absolute_error({"www": 9.0, "lll": 8.5, "wll": 5.0}, simulated) == pytest.approx(
        0.5
    )


def test_the_class_constant_estimates_a_course_from_the_other_courses_only() -> None:
    distances = {
        1: {"www": 10.0, "lll": 2.0},
        2: {"www": 4.0, "lll": 6.0},
        3: {"www": 1.0, "lll": 7.0},
    }
    means = leave_one_out_means(distances)
    assert means[1] == pytest.approx({"www": 2.5, "lll": 6.5})
    assert means[3] == pytest.approx({"www": 7.0, "lll": 4.0})
    # Alone in its class, a course has nothing to be ranked by.
    assert leave_one_out_means({4: {"www": 1.0}}) == {}


@given(
    st.dictionaries(
        st.integers(0, 20),
        st.fixed_dictionaries({"www": st.floats(0, 20), "lwl": st.floats(0, 20)}),
        min_size=2,
        max_size=6,
    ),
    st.floats(0, 20),
)
def test_a_courses_own_distances_never_enter_its_class_constant(
    distances: dict[int, dict[str, float]], changed: float
) -> None:
    index = min(distances)
    altered = {**distances, index: {**distances[index], "www": changed}}
    assert leave_one_out_means(altered)[index] == leave_one_out_means(distances)[index]


def test_course_knowledge_by_hand() -> None:
    truth = np.array([[10.0, 9.0], [8.0, 9.0]])  # the second course reverses the designs
    # Its interaction: +-0.5 in a checkerboard (design means 9, 9; course means 9.5, 8.5).
    assert interaction(truth) == pytest.approx(np.array([[0.5, -0.5], [-0.5, 0.5]]))
    assert course_knowledge(truth * 2 + 1, truth) == pytest.approx(1.0)
    assert course_knowledge(truth[::-1], truth) == pytest.approx(-1.0)
    # A constant per design (the class alone) knows nothing of the courses.
    class_only = np.array([[10.0, 9.0], [10.0, 9.0]])
    assert course_knowledge(class_only, truth) == 0.0


tables = arrays(np.float64, (4, 3), elements=st.floats(-20, 20))


@given(
    tables,
    tables,
    arrays(np.float64, (4, 1), elements=st.floats(-5, 5)),
    arrays(np.float64, (1, 3), elements=st.floats(-5, 5)),
)
def test_course_knowledge_ignores_what_moves_a_whole_course_or_a_whole_design(
    estimates: np.ndarray, truth: np.ndarray, per_course: np.ndarray, per_design: np.ndarray
) -> None:
    """A shift of every design on one course, or of one design on every course, changes
    no course's ordering beyond the class's, so it cannot change the measure."""
    shifted = estimates + per_course + per_design
    value = course_knowledge(estimates, truth)
    assert course_knowledge(per_course + per_design, truth) == 0.0
    assert -1.0 - 1e-9 <= value <= 1.0 + 1e-9
    assert course_knowledge(shifted, truth) == pytest.approx(value, abs=1e-6)
