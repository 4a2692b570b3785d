"""Registration of the config schemas with Hydra's ConfigStore (one of the two places that
see Hydra; the other is ``designrl.apps``)."""

from __future__ import annotations

from hydra.core.config_store import ConfigStore

from designrl.config.schema import (
    AppConfig,
    ControllerConfig,
    DesignSpaceConfig,
    RobotConfig,
    SimConfig,
    TerrainConfig,
)


def register_configs() -> None:
    """Register the schemas so the YAML in ``conf/`` is validated against them.

    The root schema types every group of ``config.yaml``; the groups that can also be
    placed elsewhere (``terrain@train.terrain``) get their own schema entry.
    """
    store = ConfigStore.instance()
    store.store(name="app_schema", node=AppConfig)
    store.store(group="design_space", name="design_space_schema", node=DesignSpaceConfig)
    store.store(group="robot", name="robot_schema", node=RobotConfig)
    store.store(group="terrain", name="terrain_schema", node=TerrainConfig)
    store.store(group="sim", name="sim_schema", node=SimConfig)
    store.store(group="controller", name="controller_schema", node=ControllerConfig)
