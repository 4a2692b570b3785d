"""The central DQN learner: double-DQN targets without discount, prioritized updates, a
target network, and the linear schedules of exploration and importance weights.

Episodes are N_max steps long and undiscounted (the paper's return is the plain sum), so the
target of a non-terminal step is the target network's value of the online network's best
next module, and the target of the last step is the reward itself (with
``terminal_loss=squared`` regressed with squared error: toward the mean distance).

With ``dqn.weight_average`` the learner also keeps an exponential moving average of the
online weights: the network a run hands on (``trained``), smoother than the online one,
whose last few hundred updates move it around.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn

from designrl.config.schema import DQNConfig, TerminalLoss
from designrl.rl.network import QNetwork
from designrl.rl.replay import ReplaySample


@dataclass(frozen=True)
class LinearSchedule:
    """``start`` at step 0, ``end`` from ``duration`` steps on, linear in between."""

    start: float
    end: float
    duration: int

    def value(self, step: int) -> float:
        if self.duration <= 0:
            return self.end
        fraction = min(max(step / self.duration, 0.0), 1.0)
        return self.start + fraction * (self.end - self.start)


class UpdateStats(NamedTuple):
    """What one optimizer step reports (keys of the ``train/`` metrics)."""

    td_loss: float
    td_error_mean: float
    td_error_max: float
    q_mean: float
    q_max: float
    grad_norm: float


class DQNLearner:
    """Owns the online and target networks and the optimizer."""

    def __init__(self, network: QNetwork, config: DQNConfig) -> None:
        if config.batch_size < 1 or config.lr <= 0:
            raise ValueError("dqn.batch_size must be >= 1 and dqn.lr > 0")
        if config.target_update_interval < 1 and not 0 < config.polyak_tau <= 1:
            raise ValueError("set dqn.target_update_interval >= 1 or dqn.polyak_tau in (0, 1]")
        self.config = config
        self.online = network
        self.target = self._frozen_copy()
        self.averaged = self._frozen_copy() if config.weight_average > 0 else None
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.lr)
        self.updates = 0

    def _frozen_copy(self) -> QNetwork:
        """A network of the online one's shape and weights that no optimizer touches."""
        network = self.online
        copy = QNetwork(
            network.grid_shape,
            network.state_size,
            network.n_actions,
            self.config.conv_channels,
            self.config.kernel_size,
            self.config.hidden_sizes,
            self.config.height_scale,
            network.heads,
            network.global_pool,
        )
        copy.load_state_dict(network.state_dict())
        copy.requires_grad_(False)
        return copy

    @property
    def trained(self) -> QNetwork:
        """The network a run hands on: the weights' average if there is one, else online."""
        return self.averaged if self.averaged is not None else self.online

    @torch.no_grad()
    def q_values(self, terrain: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Online Q-values for a batch of (terrain grid, state) pairs."""
        q: torch.Tensor = self.online(torch.as_tensor(terrain), torch.as_tensor(states))
        return q.numpy()

    def update(self, batch: ReplaySample) -> tuple[UpdateStats, np.ndarray]:
        """One optimizer step; returns the statistics and the batch's new |TD errors|.

        The caller gives those back to the replay buffer: the loss never touches replay.
        """
        terrain = torch.as_tensor(batch.terrain)
        state = torch.as_tensor(batch.state)
        next_state = torch.as_tensor(batch.next_state)
        action = torch.as_tensor(batch.action)
        reward = torch.as_tensor(batch.reward)
        done = torch.as_tensor(batch.done)
        weights = torch.as_tensor(batch.weights)

        # Q(s, a) of the modules actually chosen, per head: (batch, heads). s and s' share
        # their terrain, so each network runs its convolutions once per batch.
        features = self.online.terrain_features(terrain)
        q_all = self.online.heads_from_features(features, state)
        heads = q_all.shape[1]
        taken = action[:, None, None].expand(-1, heads, 1)
        q_taken = q_all.gather(2, taken).squeeze(2)
        with torch.no_grad():
            target_next = self.target.heads_from_features(
                self.target.terrain_features(terrain), next_state
            )
            # Double DQN: the online network picks the next module, the target network
            # values it (each head with its own pick); no discount, and the last step's
            # target is its reward alone.
            if self.config.double_q:
                online_next = self.online.heads_from_features(features.detach(), next_state)
                picks = online_next.argmax(2, keepdim=True)
                next_value = target_next.gather(2, picks).squeeze(2)
            else:
                next_value = target_next.max(dim=2).values
            target = reward[:, None] + torch.where(
                done[:, None], torch.zeros_like(next_value), next_value
            )
        td_error = target - q_taken
        # Huber loss weighted by the importance-sampling weights, averaged over heads and
        # the batch (Adam's steps do not depend on the 1/heads scale of a head's gradient).
        per_item = nn.functional.huber_loss(
            q_taken, target, reduction="none", delta=self.config.huber_delta
        )
        if self.config.terminal_loss == TerminalLoss.squared:
            # Half the squared error: Huber's own inside delta, so only the tails change.
            per_item = torch.where(done[:, None], 0.5 * td_error.square(), per_item)
        loss = (weights[:, None] * per_item).mean()

        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        grad_norm = nn.utils.clip_grad_norm_(self.online.parameters(), self.config.grad_clip)
        self.optimizer.step()
        self.updates += 1
        self._update_target()
        self._update_average()

        # The priority of a transition: its |TD error| averaged over heads.
        errors = td_error.detach().abs().mean(dim=1)
        stats = UpdateStats(
            float(loss.detach()),
            float(errors.mean()),
            float(errors.max()),
            float(q_taken.detach().mean()),
            float(q_all.detach().max()),
            float(grad_norm),
        )
        return stats, errors.numpy()

    def _update_target(self) -> None:
        if self.config.polyak_tau > 0:
            tau = self.config.polyak_tau
            with torch.no_grad():
                for target, online in zip(
                    self.target.parameters(), self.online.parameters(), strict=True
                ):
                    target.mul_(1 - tau).add_(online, alpha=tau)
        elif self.updates % self.config.target_update_interval == 0:
            self.target.load_state_dict(self.online.state_dict())

    def _update_average(self) -> None:
        if self.averaged is None:
            return
        # The decay is held lower for the first updates (as TensorFlow's moving average
        # does with num_updates), so the average does not keep the random initial weights.
        # n updates before this one: (1 + n) / (10 + n), n = self.updates - 1.
        decay = min(self.config.weight_average, self.updates / (9 + self.updates))
        with torch.no_grad():
            for average, online in zip(
                self.averaged.parameters(), self.online.parameters(), strict=True
            ):
                average.lerp_(online, 1 - decay)

    def state_dict(self) -> dict[str, Any]:
        return {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            **({"averaged": self.averaged.state_dict()} if self.averaged is not None else {}),
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        if self.averaged is not None:
            self.averaged.load_state_dict(state["averaged"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = int(state["updates"])
