"""Headless rollout recordings: PyBullet's TinyRenderer, a camera that follows the robot."""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np
from PIL import Image

from designrl.errors import UsageError
from designrl.runtime.files import atomic_write
from designrl.sim.design import Design
from designrl.sim.simulator import Simulator, pybullet
from designrl.sim.terrain import HeightMap

FORMATS = (".gif", ".mp4")


def colorize(simulator: Simulator, body: int) -> None:
    """Colours for people: grey floor, sand blocks, blue chassis, orange legs, dark wheels."""
    client = simulator.client
    floor, *blocks = simulator.terrain_bodies
    client.changeVisualShape(floor, -1, rgbaColor=(0.62, 0.66, 0.62, 1))
    for block in blocks:
        client.changeVisualShape(block, -1, rgbaColor=(0.85, 0.70, 0.45, 1))
    client.changeVisualShape(body, -1, rgbaColor=(0.15, 0.35, 0.75, 1))
    for joint in range(client.getNumJoints(body)):
        link = client.getJointInfo(body, joint)[12].decode()
        if link.endswith("_wheel"):
            colour = (0.12, 0.12, 0.12, 1)
        elif "wheel" in link:
            colour = (0.35, 0.35, 0.40, 1)
        else:
            colour = (0.95, 0.55, 0.15, 1)
        client.changeVisualShape(body, joint, rgbaColor=colour)


def camera_frame(
    simulator: Simulator, body: int, width: int = 320, height: int = 240
) -> np.ndarray:
    """One RGB frame from behind and to the side of the robot, looking at it."""
    client = simulator.client
    (x, y, _), _ = client.getBasePositionAndOrientation(body)
    view = client.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=(x, y, 0.1),
        distance=2.2,
        yaw=-40,
        pitch=-30,
        roll=0,
        upAxisIndex=2,
    )
    projection = client.computeProjectionMatrixFOV(
        fov=60, aspect=width / height, nearVal=0.05, farVal=30
    )
    _, _, rgba, _, _ = client.getCameraImage(
        width, height, view, projection, renderer=pybullet.ER_TINY_RENDERER
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]


def record_rollout(
    simulator: Simulator,
    design: Design,
    height_map: HeightMap,
    seed: int,
    path: Path,
    every: int = 2,
    size: tuple[int, int] = (320, 240),
) -> float:
    """Simulate one trial, write it as a GIF (or MP4 when a writer is installed); returns the
    trial's distance. The file is written under a temporary name, then renamed."""
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise UsageError(f"render file {path}: allowed formats {', '.join(FORMATS)}")
    frames: list[np.ndarray] = []

    def grab(body: int, step: int, distance: float) -> None:
        if step == 0:
            colorize(simulator, body)
        if step % every == 0:
            frames.append(camera_frame(simulator, body, *size))

    result = simulator.simulate(design, height_map, 1, seed, on_step=grab)
    fps = max(1, round(1 / (simulator.sim.control_dt * every)))
    with atomic_write(path) as temporary:
        if suffix == ".gif":
            images = [Image.fromarray(f) for f in frames]
            images[0].save(
                temporary,
                save_all=True,
                append_images=images[1:],
                duration=round(1000 / fps),
                loop=0,
            )
        else:
            try:
                iio.imwrite(temporary, np.stack(frames), fps=fps, extension=".mp4")
            except (ImportError, ValueError, OSError) as error:
                raise UsageError(
                    f"render=mp4 needs an MP4 writer (pip install imageio-ffmpeg): {error}"
                ) from None
    return result.mean
