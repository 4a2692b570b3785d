"""Every config group option composes into the typed schema; bad keys fail with their name."""

from __future__ import annotations

import dataclasses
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
        ("controller=neural", "unknown controller preset 'neural'"),
        ("nonsense=1", "Key 'nonsense' not in 'AppConfig'"),
    ],
)
def test_bad_overrides_name_the_key(override: str, fragment: str) -> None:
    with pytest.raises(UsageError) as error:
        load_config([override])
    assert fragment in str(error.value)


def _differences(composed: object, declared: object, path: str = "") -> list[str]:
    if dataclasses.is_dataclass(composed) and not isinstance(composed, type):
        return [
            difference
            for item in dataclasses.fields(composed)
            for difference in _differences(
                getattr(composed, item.name), getattr(declared, item.name), f"{path}.{item.name}"
            )
        ]
    return [] if composed == declared else [f"{path}: yaml {composed!r}, schema {declared!r}"]


def test_the_yaml_defaults_are_the_schemas_defaults() -> None:
    """The schema's defaults are what the docs and the help print; the YAML is what runs.
    A lever defined one way in each was once measured as the other."""
    # Given only by presets: the kit's geometry, and the training terrain group.
    preset_only = {".design_space.slots", ".robot.chassis.mounts"}
    differences = [
        difference
        for difference in _differences(load_config([]), AppConfig())
        if difference.split(":")[0] not in preset_only
        and not difference.startswith(".train.terrain.")
    ]
    assert differences == []


def test_a_checked_config_is_composed_once_and_used_once(monkeypatch: pytest.MonkeyPatch) -> None:
    from designrl.config import loading

    composed: list[tuple[str, ...]] = []
    real = loading.compose_config

    def counting(overrides: list[str], return_hydra_config: bool = False) -> object:
        composed.append(tuple(overrides))
        return real(overrides, return_hydra_config)

    monkeypatch.setattr(loading, "compose_config", counting)
    loading.check_config(["trials=2"])
    assert loading.load_config(["trials=2"]).trials == 2  # the command's own call: no compose
    assert composed == [("trials=2",)]
    assert loading.load_config(["trials=2"]).trials == 2  # used once: composed afresh
    loading.check_config(["trials=3"])
    assert loading.load_config(["trials=4"]).trials == 4  # other overrides: never the kept one
    assert composed == [("trials=2",), ("trials=2",), ("trials=3",), ("trials=4",)]
    with pytest.raises(UsageError, match="trials=0"):
        loading.check_config(["trials=0"])
