"""Normalisation statistics of the 66-number frames, stored with the models.

Scheme (Holden et al. 2016): a per-channel mean; **one shared standard deviation for all
63 joint-position channels**, and a separate one for each of the three velocity channels
(sideways, forward, turning).

Why shared for positions: per-channel scaling would blow up channels that barely move
(the hips' local x/z are ~0 by construction, the head's sideways offset is tiny) and
make the autoencoder spend its capacity on noise there, and it would distort the body's
proportions in the reconstruction loss (an error of 1 cm weighs the same on every
joint). The velocities are different physical quantities (m/s, rad/s) with their own
scales, so each gets its own std. Any std below ``MIN_STD`` is raised to it.

``Normalizer.fit(frames)`` takes (F, 66) or (n, T, 66) arrays; ``to_arrays()`` /
``from_arrays()`` give the two float32 vectors ``mean`` and ``std`` (66,) under the names
``norm_mean`` / ``norm_std`` for a tensor store.
"""
from __future__ import annotations

from typing import Dict, Mapping

import numpy as np

from .features import N_CHANNELS, POSITION_CHANNELS

MIN_STD = 1e-4
SCHEMES = ("holden", "per_channel")


class Normalizer:
    """Per-channel mean and std of the 66-number frames (see the module doc)."""

    def __init__(self, mean, std):
        self.mean = np.ascontiguousarray(mean, dtype=np.float32).reshape(-1)
        self.std = np.ascontiguousarray(std, dtype=np.float32).reshape(-1)
        if self.mean.shape != self.std.shape or self.mean.size < 1:
            raise ValueError(f"mean and std must have the same length, got "
                             f"{self.mean.shape} and {self.std.shape}")
        if not (np.isfinite(self.mean).all() and np.isfinite(self.std).all()
                and (self.std > 0).all()):
            raise ValueError("normalisation statistics must be finite with std > 0")

    @classmethod
    def fit(cls, frames, scheme: str = "holden") -> "Normalizer":
        """Statistics of frames (..., 66); scheme 'holden' (default) or 'per_channel'."""
        x = np.asarray(frames, dtype=np.float64)
        if x.ndim < 2 or x.shape[-1] != N_CHANNELS:
            raise ValueError(f"frames must end with {N_CHANNELS} channels, got {x.shape}")
        x = x.reshape(-1, N_CHANNELS)
        if x.shape[0] < 1:
            raise ValueError("cannot fit normalisation on no frames")
        mean = x.mean(axis=0)
        std = x.std(axis=0)
        if scheme == "holden":
            pos = x[:, POSITION_CHANNELS] - mean[POSITION_CHANNELS]
            std[POSITION_CHANNELS] = np.sqrt((pos ** 2).mean())
        elif scheme != "per_channel":
            raise ValueError(f"unknown normalisation scheme '{scheme}', expected {SCHEMES}")
        return cls(mean, np.maximum(std, MIN_STD))

    def normalize(self, x) -> np.ndarray:
        """(x - mean) / std, float32, any shape ending with the channels."""
        return ((np.asarray(x, dtype=np.float32) - self.mean) / self.std).astype(np.float32)

    def denormalize(self, y) -> np.ndarray:
        """y * std + mean, float32."""
        return (np.asarray(y, dtype=np.float32) * self.std + self.mean).astype(np.float32)

    def to_arrays(self, prefix: str = "norm_") -> Dict[str, np.ndarray]:
        """{prefix + 'mean': (66,), prefix + 'std': (66,)} float32 for a tensor store."""
        return {prefix + "mean": self.mean.copy(), prefix + "std": self.std.copy()}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], prefix: str = "norm_"
                    ) -> "Normalizer":
        """Inverse of to_arrays."""
        try:
            return cls(arrays[prefix + "mean"], arrays[prefix + "std"])
        except KeyError as exc:
            raise ValueError(f"normalisation arrays missing: {exc.args[0]}") from None
