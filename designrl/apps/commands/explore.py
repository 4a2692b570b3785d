"""``designrl explore``: the web app (default) or PyBullet's own window (``gui=pybullet``)."""

from __future__ import annotations

from collections.abc import Sequence

from designrl.apps.explorer.app import serve
from designrl.apps.explorer.desktop import check_display, run_desktop
from designrl.apps.explorer.session import ExplorerSession
from designrl.config.loading import load_config
from designrl.config.schema import Gui
from designrl.select.reference import checkpoint_or_reference
from designrl.select.selector import load_selector
from designrl.sim.factory import make_design_space


def run(overrides: Sequence[str]) -> int:
    config = load_config(overrides)
    space = make_design_space(config)
    if config.gui is Gui.pybullet:
        check_display()  # before loading anything: PyBullet exits the process without one
    selector = load_selector(checkpoint_or_reference(config), config.logger)
    session = ExplorerSession(config, space, selector)
    if config.gui is Gui.pybullet:
        return run_desktop(session)
    return serve(session)
