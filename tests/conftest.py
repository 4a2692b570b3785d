"""Shared fixtures (the composed default config, one simulator per test session) and the
test tiers: every test lives in tests/unit, tests/integration or tests/system and is marked
with its folder's tier, so `pytest -m unit` is the fast developer loop (`make test-fast`)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from designrl.config.loading import load_config
from designrl.config.schema import AppConfig
from designrl.sim.design import DesignSpace
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.simulator import Simulator

REPO = Path(__file__).resolve().parent.parent
TIERS = ("unit", "integration", "system")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark each test with its tier; a test outside the tier folders is an error."""
    for item in items:
        tier = item.path.parent.name
        if tier not in TIERS:
            raise pytest.UsageError(
                f"{item.nodeid}: tests live in tests/unit, tests/integration or tests/system"
            )
        item.add_marker(getattr(pytest.mark, tier))


@pytest.fixture(autouse=True)
def _ieee_floats_after_each_test() -> Iterator[None]:
    """Building a trainer or loading a network flushes denormal floats for the whole process
    (``torch.set_flush_denormal``, for fast CPU inference); a later test in the same process
    must not inherit it (Hypothesis refuses to draw floats under it)."""
    yield
    torch.set_flush_denormal(False)


@pytest.fixture()
def app_config() -> AppConfig:
    return load_config([])


@pytest.fixture(scope="session")
def space() -> DesignSpace:
    return make_design_space(load_config([]))


@pytest.fixture(scope="session")
def simulator() -> Iterator[Simulator]:
    config = load_config([])
    with make_simulator(config, make_design_space(config)) as simulator:
        yield simulator


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Figures that tests measured on the way (not asserted), shown at the end of the run."""
    from tests.system.test_explorer_browser import FIGURES

    if FIGURES:
        terminalreporter.section("figures measured by the tests")
        for name, value in FIGURES.items():
            terminalreporter.write_line(f"{name}: {value}")
