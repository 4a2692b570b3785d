"""Shared fixtures: the composed default config and one simulator per test session."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from designrl.config.loading import load_config
from designrl.config.schema import AppConfig
from designrl.sim.design import DesignSpace
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.simulator import Simulator

REPO = Path(__file__).resolve().parent.parent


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
    from tests.test_explorer_browser import FIGURES

    if FIGURES:
        terminalreporter.section("figures measured by the tests")
        for name, value in FIGURES.items():
            terminalreporter.write_line(f"{name}: {value}")
