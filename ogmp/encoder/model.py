"""The mode encoder: an LSTM auto-encoder from a relative state trajectory to a latent mode (paper Eq. 9).

``z = ξ(x[t, t+Δt])`` with ``dim z ≪ (Δt/dt) dim x``: an encoder LSTM reads the (normalised) trajectory
``(B, T, F)`` and its last hidden state is mapped linearly to ``z (B, latent)``; the decoder feeds ``z``
at every step to a decoder LSTM whose outputs map linearly back to ``(B, T, F)``.
"""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["ModeEncoder"]


class ModeEncoder(nn.Module):
    """LSTM auto-encoder (paper: 32 hidden units, latent dimension 2).

    Parameters
    ----------
    n_features : int
        Features per time step (13 for :func:`~ogmp.encoder.reference_features`).
    hidden : int
        LSTM hidden units of the encoder and decoder.
    latent : int
        Dimension of the latent mode ``z``.
    """

    def __init__(self, n_features: int = 13, hidden: int = 32, latent: int = 2) -> None:
        super().__init__()
        for name, value in (("n_features", n_features), ("hidden", hidden), ("latent", latent)):
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name}: must be a positive integer, got {value!r}")
        self.n_features, self.hidden, self.latent = n_features, hidden, latent
        self.encoder = nn.LSTM(n_features, hidden, batch_first=True)
        self.to_latent = nn.Linear(hidden, latent)
        self.from_latent = nn.Linear(latent, hidden)
        self.decoder = nn.LSTM(latent, hidden, batch_first=True)
        self.to_features = nn.Linear(hidden, n_features)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, T, F)`` normalised trajectories → ``(B, latent)``."""
        if x.ndim != 3 or x.shape[-1] != self.n_features:
            raise ValueError(f"x: expected shape (B, T, {self.n_features}), got {tuple(x.shape)}")
        _, (h, _) = self.encoder(x)
        return self.to_latent(h[-1])

    def decode(self, z: torch.Tensor, steps: int) -> torch.Tensor:
        """``(B, latent)`` → ``(B, steps, F)``."""
        h0 = torch.tanh(self.from_latent(z)).unsqueeze(0)
        out, _ = self.decoder(z.unsqueeze(1).expand(-1, steps, -1), (h0, torch.zeros_like(h0)))
        return self.to_features(out)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.encode(x)
        return self.decode(z, x.shape[1]), z
