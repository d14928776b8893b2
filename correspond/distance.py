"""D(internal state, observed state) >= 0: a small seeded torch network over pair features, or
(an ablation) a hand-made one with nothing to learn."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from correspond.features import FeatureSet, hand_distance, pair_features

CHUNK_PAIRS = 65536


class DistanceNet(nn.Module):
    """Pair features -> one hidden layer -> softplus, so D is smooth and never negative."""

    def __init__(self, n_inputs: int, generator: torch.Generator, hidden: int = 32,
                 differences: bool = True):
        super().__init__()
        self.differences = differences  # whether the pair features hold the differences
        self.hidden = nn.Linear(n_inputs, hidden)
        self.out = nn.Linear(hidden, 1)
        for layer in (self.hidden, self.out):
            bound = 1.0 / np.sqrt(layer.in_features)
            nn.init.uniform_(layer.weight, -bound, bound, generator=generator)
            nn.init.uniform_(layer.bias, -bound, bound, generator=generator)

    def forward(self, pairs: torch.Tensor) -> torch.Tensor:
        return nn.functional.softplus(self.out(torch.tanh(self.hidden(pairs)))).squeeze(-1)

    def pairs(self, fs: FeatureSet, states: np.ndarray, slices: np.ndarray) -> torch.Tensor:
        """D for the given (state, slice) pairs, with gradients."""
        x = torch.as_tensor(pair_features(fs, states, slices, self.differences),
                            dtype=torch.float32)
        return self(x)

    @torch.no_grad()
    def matrix(self, fs: FeatureSet) -> np.ndarray:
        """The full (S, J) matrix, evaluated in batches of at most CHUNK_PAIRS pairs."""
        n_states, n_obs = fs.internal.shape[0], fs.observed.shape[0]
        out = np.empty((n_states, n_obs), dtype=np.float64)
        rows = max(1, CHUNK_PAIRS // n_obs)
        slices = np.tile(np.arange(n_obs), rows)
        for s0 in range(0, n_states, rows):
            s1 = min(n_states, s0 + rows)
            states = np.repeat(np.arange(s0, s1), n_obs)
            values = self.pairs(fs, states, slices[: len(states)]).numpy()
            out[s0:s1] = values.reshape(s1 - s0, n_obs)
        return out


class HandDistance(DistanceNet):
    """D = the summed |x_int - x_obs| over the items (`features.hand_distance`): no parameters,
    nothing learned; the baseline a learned D should beat."""

    def __init__(self):
        nn.Module.__init__(self)

    def pairs(self, fs: FeatureSet, states: np.ndarray, slices: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(hand_distance(fs, states, slices), dtype=torch.float32)
