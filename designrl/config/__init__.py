"""Typed configuration: the schema (plain dataclasses, no Hydra), its registration with
Hydra, and the one place where ``conf/`` is composed into an ``AppConfig``.

Importing ``designrl.config.schema`` does not import Hydra: rollout actors and the
simulator read their typed sections without it.
"""
