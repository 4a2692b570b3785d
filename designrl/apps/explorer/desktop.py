"""``designrl explore gui=pybullet``: the explorer in PyBullet's own window.

The same controls as the web page, as PyBullet debug sliders (tallest block, block density,
course seed, and which ranked design drives). Every change regenerates the course, re-runs
selection (printed in the terminal and shown in the window) and restarts the drive. It
needs a display: without one PyBullet's GUI ends the whole process, so the display is
checked first and its absence reported in one line.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os
import sys
import time
from collections.abc import Callable

from designrl.apps.explorer.controls import TerrainControls
from designrl.apps.explorer.session import ExplorerSession
from designrl.apps.explorer.worker import Pacer
from designrl.errors import UsageError
from designrl.sim.factory import make_simulator
from designrl.sim.simulator import Simulator, pybullet
from designrl.sim.terrain import HeightMap

NO_DISPLAY_HINT = (
    "run `designrl explore` without gui= for the browser explorer, which works headless, "
    "or start this from a desktop session (or under xvfb-run)"
)


def check_display() -> None:
    """Refuse ``gui=pybullet`` where no X display can be opened (Linux; macOS and Windows
    have their own window systems and need no check)."""
    if not sys.platform.startswith("linux"):
        return
    display = os.environ.get("DISPLAY", "")
    if not display:
        raise UsageError(f"gui=pybullet needs a display and DISPLAY is not set: {NO_DISPLAY_HINT}")
    name = ctypes.util.find_library("X11") or "libX11.so.6"
    try:
        x11 = ctypes.CDLL(name)
    except OSError:
        raise UsageError(
            f"gui=pybullet needs the X11 client library ({name}), not found here: {NO_DISPLAY_HINT}"
        ) from None
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    handle = x11.XOpenDisplay(display.encode())
    if not handle:
        raise UsageError(
            f"gui=pybullet: cannot open the display DISPLAY={display!r}: {NO_DISPLAY_HINT}"
        )
    x11.XCloseDisplay(handle)


class _SliderMovedError(Exception):
    """A slider moved during a drive: start again with the new values."""


class _TimeUpError(Exception):
    """``explore.max_seconds`` passed."""


def run_desktop(session: ExplorerSession) -> int:
    config = session.config
    explore = config.explore
    deadline = time.monotonic() + explore.max_seconds if explore.max_seconds else None
    simulator = make_simulator(config, session.space, gui=True)
    client = simulator.client
    for flag in (pybullet.COV_ENABLE_SHADOWS, pybullet.COV_ENABLE_RGB_BUFFER_PREVIEW):
        client.configureDebugVisualizer(flag, 0)
    sliders = {
        "height": client.addUserDebugParameter(
            "tallest block (m)", *explore.height_range, explore.height
        ),
        "density": client.addUserDebugParameter(
            "block density (/m2)", *explore.density_range, explore.density
        ),
        "seed": client.addUserDebugParameter("course seed", 0, 1000, config.terrain.seed),
        "rank": client.addUserDebugParameter("drive design ranked", 1, explore.shown, 1),
    }

    def read() -> tuple[TerrainControls, int]:
        values = {name: client.readUserDebugParameter(item) for name, item in sliders.items()}
        controls = TerrainControls(
            round(values["height"], 3), round(values["density"], 2), round(values["seed"])
        )
        return controls, round(values["rank"])

    print("designrl explorer (PyBullet window): move the sliders; close the window to stop")
    try:
        while True:
            controls, rank = read()
            terrain = session.generated(controls)
            view = session.select(terrain, controls.seed)
            designs = [d.design for d in view.designs]
            if not designs:
                print("  no valid design sampled for this course", flush=True)
                time.sleep(0.2)
                if deadline is not None and time.monotonic() > deadline:
                    raise _TimeUpError
                continue
            design = designs[min(rank, len(designs)) - 1]
            ranking = ", ".join(f"{d.design} {d.estimate:.2f} m" for d in view.designs[:5])
            print(
                f"tallest block {controls.height:.3f} m, density {controls.density:.2f} /m2, "
                f"seed {controls.seed}: {ranking}; driving {design}",
                flush=True,
            )
            shown = (controls, rank)
            _drive(session, simulator, terrain.height_map, design, ranking, shown, read, deadline)
    except _TimeUpError:
        pass
    except pybullet.error as error:
        if "not connected" not in str(error).lower():
            raise  # a real PyBullet failure, not the user closing the window

    finally:
        with contextlib.suppress(Exception):
            simulator.close()
    return 0


def _drive(
    session: ExplorerSession,
    simulator: Simulator,
    height_map: HeightMap,
    design_text: str,
    ranking: str,
    shown: tuple[TerrainControls, int],
    read: Callable[[], tuple[TerrainControls, int]],
    deadline: float | None,
) -> None:
    """Drive one design trial after trial until a slider moves (or time is up)."""
    client = simulator.client
    design = session.space.parse(design_text)
    pacer = Pacer(session.config.sim.control_dt / session.config.explore.speed)

    def interrupted() -> bool:
        if deadline is not None and time.monotonic() > deadline:
            raise _TimeUpError
        return read() != shown

    def on_step(body: int, step: int, distance: float) -> None:
        if step == 0:
            pacer.restart()  # the clock starts when the robot does, not at the build
            client.removeAllUserDebugItems()
            client.addUserDebugText(
                f"{design_text}: {ranking}", (0.0, 2.3, 0.6), (0.1, 0.1, 0.1), 1.2
            )
        (x, y, _), _ = client.getBasePositionAndOrientation(body)
        client.resetDebugVisualizerCamera(2.5, -40, -30, (x, y, 0.1))
        if not pacer.wait(step, interrupted):
            raise _SliderMovedError

    trial = 0
    while True:
        try:
            result = simulator.simulate(design, height_map, 1, trial, on_step)
        except _SliderMovedError:
            return
        print(f"  {design_text} trial {trial + 1}: {result.mean:.2f} m", flush=True)
        trial += 1
