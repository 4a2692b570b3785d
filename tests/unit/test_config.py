"""Every config group option composes into the typed schema; bad keys fail with their name."""

from __future__ import annotations

from pathlib import Path

import pytest

from designrl.config.loading import CONF_DIR, load_config
from designrl.config.schema import AppConfig, TerrainConfig
from designrl.errors import UsageError
from designrl.sim.design import DesignSpace

GROUPS = sorted(p.name for p in Path(CONF_DIR).iterdir() if p.is_dir())
OPTIONS = [(g, p.stem) for g in GROUPS for p in sorted((Path(CONF_DIR) / g).glob("*.yaml"))]


def test_there_are_presets_for_each_concern() -> None:
    assert {"design_space", "robot", "terrain", "sim", "controller"} <= set(GROUPS)
    assert {"flat", "low", "mid", "high"} <= {name for g, name in OPTIONS if g == "terrain"}


@pytest.mark.parametrize(("group", "option"), OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_every_group_option_composes_into_the_schema(group: str, option: str) -> None:
    config = load_config([f"{group}={option}"])
    assert isinstance(config, AppConfig)
    if group == "terrain":
        assert isinstance(config.terrain, TerrainConfig)
        assert config.terrain.name == option
    if group == "design_space":
        assert DesignSpace.from_config(config.design_space).valid_designs()


def test_terrain_presets_order_by_block_height() -> None:
    tallest = {
        name: load_config([f"terrain={name}"]).terrain.max_block_height[1]
        for name in ("flat", "low", "mid", "high")
    }
    assert tallest["flat"] == 0 < tallest["low"] < tallest["mid"] < tallest["high"] <= 0.15


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("sim.substeps=3", "Key 'substeps' not in 'SimConfig'"),
        ("robot.leg.femur_length=long", "Value 'long'"),
        ("controller=learned", "unknown controller preset 'learned'"),
        ("nonsense=1", "Key 'nonsense' not in 'AppConfig'"),
    ],
)
def test_bad_overrides_name_the_key(override: str, fragment: str) -> None:
    with pytest.raises(UsageError) as error:
        load_config([override])
    assert fragment in str(error.value)
