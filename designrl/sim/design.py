"""The design space: module letters on slots, parsing, validity and the MDP state encoding.

A design is the module chosen for each slot, front to back (``lwl``: legs on the front
pair, wheels on the middle pair, legs on the back pair). Slots, modules and the validity
rule come from config, so the mirrored 12-design space and the 144-design space with
independent sides are the same code.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from designrl.config.schema import DesignSpaceConfig, MountConfig
from designrl.errors import UsageError

MODULE_KINDS = ("leg", "wheel", "wheel_leg", "none")
# Where a slot puts its module (``slot_sides``).
BOTH_SIDES, LEFT_SIDE, RIGHT_SIDE, MIXED_SIDES = "both", "left", "right", "mixed"


@dataclass(frozen=True)
class Slot:
    """One decision: a name and the chassis mounts that receive its module."""

    name: str
    mounts: tuple[str, ...]


@dataclass(frozen=True)
class Design:
    """A complete design: one module letter per slot, in slot order."""

    modules: tuple[str, ...]

    def __str__(self) -> str:
        return "".join(self.modules)


@dataclass(frozen=True)
class DesignSpace:
    """Slots, module letters and the validity rule of one design space."""

    name: str
    modules: tuple[str, ...]
    module_kinds: dict[str, str]
    empty_module: str
    slots: tuple[Slot, ...]
    required: frozenset[int]

    @classmethod
    def from_config(cls, config: DesignSpaceConfig) -> DesignSpace:
        """Build and check a design space; raises ``ValueError`` naming the bad entry."""
        modules = tuple(config.modules)
        if len(modules) < 2 or len(set(modules)) != len(modules):
            raise ValueError(f"design_space.modules must be distinct letters, got {modules}")
        for letter in modules:
            if len(letter) != 1:
                raise ValueError(f"design_space.modules entry {letter!r} is not one letter")
            kind = config.module_kinds.get(letter)
            if kind not in MODULE_KINDS:
                raise ValueError(
                    f"design_space.module_kinds[{letter!r}] is {kind!r}; allowed: {MODULE_KINDS}"
                )
        if config.empty_module not in modules:
            raise ValueError(f"design_space.empty_module {config.empty_module!r} not in {modules}")
        slots = tuple(Slot(s.name, tuple(s.mounts)) for s in config.slots)
        if not slots:
            raise ValueError("design_space.slots is empty")
        names = [s.name for s in slots]
        unknown = [r for r in config.required if r not in names]
        if unknown:
            raise ValueError(f"design_space.required names unknown slots {unknown}; slots: {names}")
        required = frozenset(names.index(r) for r in config.required)
        return cls(
            config.name, modules, dict(config.module_kinds), config.empty_module, slots, required
        )

    @property
    def n_slots(self) -> int:
        return len(self.slots)

    @property
    def n_modules(self) -> int:
        return len(self.modules)

    @property
    def state_size(self) -> int:
        """Length of the MDP state vector: one-hot per slot plus the one-hot of the open slot."""
        return self.n_slots * self.n_modules + self.n_slots

    def parse(self, text: str) -> Design:
        """Parse ``lwl``-style text into a complete, valid design or raise ``UsageError``."""
        allowed = ", ".join(self.modules)
        if len(text) != self.n_slots:
            slot_names = ", ".join(s.name for s in self.slots)
            raise UsageError(
                f"design {text!r} has {len(text)} modules; this design space needs "
                f"{self.n_slots}, one per slot ({slot_names}), each one of {allowed}"
            )
        for position, letter in enumerate(text):
            if letter not in self.modules:
                raise UsageError(
                    f"design {text!r}: unknown module {letter!r} at position {position + 1} "
                    f"(allowed: {allowed})"
                )
        design = Design(tuple(text))
        problem = self.why_invalid(design)
        if problem:
            raise UsageError(f"design {text!r} is invalid: {problem}")
        return design

    def why_invalid(self, design: Design) -> str | None:
        """The reason a complete design is invalid, or ``None`` when it is valid."""
        for index in sorted(self.required):
            if design.modules[index] == self.empty_module:
                return (
                    f"slot {self.slots[index].name} must hold a module, not "
                    f"{self.empty_module!r} (required slots: "
                    f"{', '.join(self.slots[i].name for i in sorted(self.required))})"
                )
        return None

    def is_valid(self, design: Design) -> bool:
        return self.why_invalid(design) is None

    def all_designs(self) -> list[Design]:
        """Every complete design, valid or not, in lexical order of module indices."""
        return [Design(combo) for combo in itertools.product(self.modules, repeat=self.n_slots)]

    def valid_designs(self) -> list[Design]:
        return [d for d in self.all_designs() if self.is_valid(d)]

    def from_actions(self, actions: Sequence[int]) -> Design:
        """The complete design built by a sequence of module indices, one per slot."""
        if len(actions) != self.n_slots:
            raise ValueError(f"expected {self.n_slots} actions, got {len(actions)}")
        return Design(tuple(self.modules[a] for a in actions))

    def to_actions(self, design: Design) -> tuple[int, ...]:
        return tuple(self.modules.index(m) for m in design.modules)

    def encode(self, partial: Sequence[int]) -> np.ndarray:
        """MDP state of a partial design (module indices of the filled slots, front first).

        One one-hot vector of length ``n_modules`` per slot (zeros while unfilled), then a
        one-hot of length ``n_slots`` marking the slot filled next (all zeros once complete),
        as in Section 3.1 of the paper.
        """
        if len(partial) > self.n_slots:
            raise ValueError(f"partial design has {len(partial)} modules > {self.n_slots} slots")
        state = np.zeros(self.state_size, dtype=np.float32)
        for slot, module in enumerate(partial):
            state[slot * self.n_modules + module] = 1.0
        if len(partial) < self.n_slots:
            state[self.n_slots * self.n_modules + len(partial)] = 1.0
        return state

    def mount_kinds(self, design: Design) -> dict[str, str]:
        """Chassis mount name -> module kind for every mount that holds a module."""
        kinds: dict[str, str] = {}
        for slot, letter in zip(self.slots, design.modules, strict=True):
            kind = self.module_kinds[letter]
            if kind != "none":
                for mount in slot.mounts:
                    kinds[mount] = kind
        return kinds


class _HasMounts(Protocol):
    @property
    def mounts(self) -> Sequence[str]: ...


def slot_sides(slots: Iterable[_HasMounts], mounts: Mapping[str, MountConfig]) -> list[str]:
    """Where each slot puts its module, judged by the mounts' positions, not their names:
    ``both`` when its mounts are mirror images of each other across the body (one module on
    both sides alike), ``left`` (y > 0) or ``right`` (y < 0) when all sit on one side, else
    ``mixed``. Mounts the chassis does not have are left out (the config's check names them)."""
    sides = []
    for slot in slots:
        places = {
            (round(mounts[m].x, 6), round(mounts[m].y, 6)) for m in slot.mounts if m in mounts
        }
        if places == {(x, -y) for x, y in places}:
            sides.append(BOTH_SIDES)
        elif all(y > 0 for _, y in places):
            sides.append(LEFT_SIDE)
        elif all(y < 0 for _, y in places):
            sides.append(RIGHT_SIDE)
        else:
            sides.append(MIXED_SIDES)
    return sides


def sides_alike(slots: Iterable[_HasMounts], mounts: Mapping[str, MountConfig]) -> bool:
    """Whether every design carries the same modules at mirrored places on its two sides, so
    mirroring a course leaves each design's value as it is (the paper's symmetric space)."""
    return all(side == BOTH_SIDES for side in slot_sides(slots, mounts))
