"""Where each training episode stands, and which may be chosen and finished next.

An episode is allocated when a worker is asked to prepare its course, becomes choosable when
that worker returns the course's observation grid, is chosen when the learner picks its
design (and goes out to the same worker), arrives with its simulated reward, and is finished
when its transitions enter replay.

Two orders. By default episodes are chosen as soon as their grid is in and finished as they
arrive, so no worker waits for another. With ``deterministic`` the learner's state at every
decision depends on the seed alone: episodes finish in the order they were chosen, and
episode k is chosen right after the (k - capacity)-th finish, from the network of that
moment, even if that means waiting for its grid. A run is then reproducible from its seed
whatever order the workers answer in.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from designrl.config.schema import TerrainConfig
from designrl.rl.episodes import EpisodeResult


@dataclass
class Episode:
    """One training episode between allocation and replay."""

    episode_id: int
    terrain: TerrainConfig
    worker: int | None = None  # the worker that holds its prepared course
    grid: np.ndarray | None = None
    actions: tuple[int, ...] | None = None
    arrived: bool = False
    reward: float = float("nan")
    result: EpisodeResult | None = None  # None for an invalid design (never simulated)

    @property
    def chosen(self) -> bool:
        return self.actions is not None


class EpisodeSchedule:
    """The episodes of a run that are not in replay yet, by id."""

    def __init__(self, capacity: int, deterministic: bool) -> None:
        if capacity < 1:
            raise ValueError(f"capacity={capacity}: must be at least 1")
        self.capacity = capacity  # episodes chosen and not finished, in deterministic order
        self.deterministic = deterministic
        self._episodes: dict[int, Episode] = {}
        self._chosen_order: list[int] = []  # chosen, not finished, in the order chosen

    def __len__(self) -> int:
        return len(self._episodes)

    def __contains__(self, episode_id: int) -> bool:
        return episode_id in self._episodes

    def __iter__(self) -> Iterator[Episode]:
        return iter(sorted(self._episodes.values(), key=lambda e: e.episode_id))

    def get(self, episode_id: int) -> Episode | None:
        return self._episodes.get(episode_id)

    @property
    def out(self) -> int:
        """Episodes chosen and not finished (out on the pool, or arrived and waiting)."""
        return len(self._chosen_order)

    def add(self, episode: Episode) -> None:
        if episode.episode_id in self._episodes:
            raise ValueError(f"episode {episode.episode_id} is already scheduled")
        self._episodes[episode.episode_id] = episode
        if episode.chosen:
            self._chosen_order.append(episode.episode_id)

    def take_grid(self, episode_id: int, grid: np.ndarray, worker: int) -> bool:
        """A prepared course's grid; False for an episode not waiting for one (a duplicate)."""
        episode = self._episodes.get(episode_id)
        if episode is None or episode.chosen or episode.grid is not None:
            return False
        episode.grid, episode.worker = grid, worker
        return True

    def _unchosen(self) -> list[Episode]:
        return sorted(
            (e for e in self._episodes.values() if not e.chosen), key=lambda e: e.episode_id
        )

    def choosable(self) -> list[Episode]:
        """Episodes whose design may be chosen now, in the order to choose them."""
        if not self.deterministic:
            return [e for e in self._unchosen() if e.grid is not None]
        ready = []
        for episode in self._unchosen()[: max(self.capacity - self.out, 0)]:
            if episode.grid is None:
                break  # the next in order is not prepared yet: wait for it
            ready.append(episode)
        return ready

    def blocked(self) -> bool:
        """Deterministic order only: the next episode to choose is due but its grid is not
        in, so nothing may finish before it is chosen (that would change the network it is
        chosen from)."""
        if not self.deterministic or self.out >= self.capacity:
            return False
        unchosen = self._unchosen()
        return bool(unchosen) and unchosen[0].grid is None

    def choose(self, episode_id: int, actions: tuple[int, ...]) -> Episode:
        episode = self._episodes[episode_id]
        if episode.chosen:
            raise ValueError(f"episode {episode_id} is already chosen")
        episode.actions = actions
        self._chosen_order.append(episode_id)
        return episode

    def arrive(self, episode_id: int, reward: float, result: EpisodeResult | None) -> bool:
        """A chosen episode's reward; False for one not out (a duplicate delivery)."""
        episode = self._episodes.get(episode_id)
        if episode is None or not episode.chosen or episode.arrived:
            return False
        episode.arrived, episode.reward, episode.result = True, reward, result
        return True

    def finishable(self) -> list[Episode]:
        """Arrived episodes that may enter replay now: all of them, or (deterministic) the
        arrived ones at the front of the choice order."""
        if not self.deterministic:
            return [self._episodes[i] for i in self._chosen_order if self._episodes[i].arrived]
        ready = []
        for episode_id in self._chosen_order:
            if not self._episodes[episode_id].arrived:
                break
            ready.append(self._episodes[episode_id])
        return ready

    def finish(self, episode_id: int) -> Episode:
        """Remove an arrived episode (its transitions go to replay)."""
        episode = self._episodes.pop(episode_id)
        self._chosen_order.remove(episode_id)
        return episode
