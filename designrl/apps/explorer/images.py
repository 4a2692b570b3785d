"""Pictures for the page: the height map seen from above, and JPEG frames of the live view.

Built with numpy and Pillow, not matplotlib: a slider change redraws the map, and this
takes a few milliseconds where a figure takes tens.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from designrl.sim.terrain import HeightMap

# Colour stops from the floor (0 m) to the top of the scale: grey-green ground, sand,
# brown, near white; the page draws the same stops as its legend.
HEIGHT_COLOURS = (
    (0.00, (112, 128, 112)),
    (0.25, (222, 196, 120)),
    (0.60, (176, 110, 60)),
    (1.00, (250, 246, 240)),
)
START_COLOUR = (220, 40, 40)


def _lookup_table() -> np.ndarray:
    levels = np.linspace(0.0, 1.0, 256)
    stops = np.array([s for s, _ in HEIGHT_COLOURS])
    colours = np.array([c for _, c in HEIGHT_COLOURS], dtype=np.float64)
    return np.stack(
        [np.interp(levels, stops, colours[:, channel]) for channel in range(3)], axis=1
    ).astype(np.uint8)


_LUT = _lookup_table()


def height_map_png(height_map: HeightMap, scale_max: float, pixels_per_cell: int = 2) -> bytes:
    """The map from above as a PNG: x (the driving direction) to the right, y up, colours
    on a fixed 0..``scale_max`` metre scale so two maps can be compared by eye; a red line
    marks the start (x = 0)."""
    heights = np.asarray(height_map.heights, dtype=np.float64)
    levels = np.clip(heights / max(scale_max, 1e-9), 0.0, 1.0)
    # heights[i, j] is x = i, y = j: the image's rows are y from the top (largest y first).
    rgb = _LUT[np.round(levels * 255).astype(np.int64)].transpose(1, 0, 2)[::-1]
    start = round((0.0 - height_map.origin[0]) / height_map.cell_size)
    if 0 <= start < rgb.shape[1]:
        rgb = rgb.copy()
        rgb[:, start] = START_COLOUR
    image = Image.fromarray(np.ascontiguousarray(rgb))
    if pixels_per_cell > 1:
        size = (image.width * pixels_per_cell, image.height * pixels_per_cell)
        image = image.resize(size, Image.Resampling.NEAREST)
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", compress_level=1)
    return buffer.getvalue()


def jpeg(frame: np.ndarray, quality: int = 80) -> bytes:
    """An RGB frame as JPEG bytes (a 320 x 240 frame is about 10-20 kB)."""
    buffer = io.BytesIO()
    Image.fromarray(frame).save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()
