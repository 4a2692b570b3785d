"""The terrain-conditioned Q-network of the paper's Fig. 4.

The height grid goes through Conv2D layers and is flattened, the design state (one-hot per
slot plus the one-hot of the slot being filled) is appended, and fully connected ReLU layers
give one Q-value per module type.

With ``heads`` > 1 the last layer is an ensemble: each head gives its own Q-values, trained
on its own targets (see ``designrl.rl.learner``); the network's Q-value is their mean and
their spread is the raw material of an estimate's uncertainty
(``designrl.rl.uncertainty``).

With ``global_pool`` the last convolution's channels are also reduced over the whole grid
(their maximum and mean) and appended to the flattened features. A linear layer over
flattened features can only weigh positions, not take a maximum over them, while whether a
wheel climbs depends on the course's tallest block wherever it stands.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


class QNetwork(nn.Module):
    """Q(terrain, partial design, module) for every module type at once."""

    def __init__(
        self,
        grid_shape: Sequence[int],
        state_size: int,
        n_actions: int,
        conv_channels: Sequence[int] = (16, 32),
        kernel_size: int = 3,
        hidden_sizes: Sequence[int] = (128, 128),
        height_scale: float = 0.1,
        heads: int = 1,
        global_pool: bool = False,
    ) -> None:
        super().__init__()
        if len(grid_shape) != 2 or min(grid_shape) < 1:
            raise ValueError(f"grid_shape must be (rows, cols), got {tuple(grid_shape)}")
        if height_scale <= 0:
            raise ValueError(f"height_scale must be positive, got {height_scale}")
        if heads < 1:
            raise ValueError(f"heads must be at least 1, got {heads}")
        self.heads = heads
        self.global_pool = global_pool
        self.grid_shape = (int(grid_shape[0]), int(grid_shape[1]))
        self.state_size = state_size
        self.n_actions = n_actions
        # Heights are metres (about 0-0.15); dividing by a fixed scale puts them near 1.
        self.height_scale = height_scale
        layers: list[nn.Module] = []
        channels = 1
        for out in conv_channels:
            layers += [
                nn.Conv2d(channels, out, kernel_size, stride=2, padding=kernel_size // 2),
                nn.ReLU(),
            ]
            channels = out
        self.conv = nn.Sequential(*layers)
        with torch.no_grad():
            flat = self._features(torch.zeros(1, 1, *self.grid_shape)).shape[1]
        fc: list[nn.Module] = []
        width = flat + state_size
        for size in hidden_sizes:
            fc += [nn.Linear(width, size), nn.ReLU()]
            width = size
        fc.append(nn.Linear(width, heads * n_actions))
        self.head = nn.Sequential(*fc)

    def forward(self, terrain: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """``terrain``: (batch, rows, cols) heights in metres; ``state``: (batch, state_size).
        Returns (batch, n_actions)."""
        return self.q_from_features(self.terrain_features(terrain), state)

    def terrain_features(self, terrain: torch.Tensor) -> torch.Tensor:
        """The flattened convolutional features of a batch of height grids (and, with
        ``global_pool``, each channel's maximum and mean over the grid)."""
        return self._features(terrain.unsqueeze(1) / self.height_scale)

    def _features(self, grids: torch.Tensor) -> torch.Tensor:
        maps: torch.Tensor = self.conv(grids)
        flat = maps.flatten(1)
        if not self.global_pool:
            return flat
        return torch.cat([flat, maps.amax(dim=(2, 3)), maps.mean(dim=(2, 3))], dim=1)

    def q_from_features(self, features: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Q-values from terrain features (the heads' mean): lets one terrain pass serve
        several states. Returns (batch, n_actions)."""
        q = self.heads_from_features(features, state)
        return q[:, 0] if self.heads == 1 else q.mean(dim=1)

    def heads_from_features(self, features: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Every head's Q-values: (batch, heads, n_actions)."""
        q: torch.Tensor = self.head(torch.cat([features, state], dim=1))
        return q.view(q.shape[0], self.heads, self.n_actions)
