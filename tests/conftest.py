"""Shared fixtures: the composed default config and one evaluator per test session."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from designrl.cli import load_config
from designrl.config import AppConfig
from designrl.design import DesignSpace
from designrl.factory import make_design_space, make_evaluator
from designrl.sim import Evaluator

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture()
def app_config() -> AppConfig:
    return load_config([])


@pytest.fixture(scope="session")
def space() -> DesignSpace:
    return make_design_space(load_config([]))


@pytest.fixture(scope="session")
def evaluator() -> Iterator[Evaluator]:
    config = load_config([])
    with make_evaluator(config, make_design_space(config)) as evaluator:
        yield evaluator


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Figures that tests measured on the way (not asserted), shown at the end of the run."""
    from tests.test_explorer_browser import FIGURES

    if FIGURES:
        terminalreporter.section("figures measured by the tests")
        for name, value in FIGURES.items():
            terminalreporter.write_line(f"{name}: {value}")
