"""Training, saving and loading the mode encoder; :class:`TrainedEncoder` turns references into latents."""

from __future__ import annotations

import os
import pathlib
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from ogmp.encoder.dataset import FEATURE_NAMES, ModeDataset, reference_features
from ogmp.encoder.model import ModeEncoder
from ogmp.io import write_atomic
from ogmp.oracles import Reference

__all__ = ["EncoderConfig", "TrainedEncoder", "load_encoder", "save_encoder", "train_encoder"]


@dataclass(frozen=True)
class EncoderConfig:
    """Auto-encoder size and training schedule (paper: 32 hidden, latent 2, MSE, 2000 epochs)."""

    hidden: int = 32
    latent: int = 2
    epochs: int = 2000
    lr: float = 3e-3
    batch_size: int = 64
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("hidden", "latent", "epochs", "batch_size"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name}: must be a positive integer, got {value!r}")
        if not (np.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"lr: must be a positive learning rate, got {self.lr!r}")


@dataclass
class TrainedEncoder:
    """A trained :class:`ModeEncoder` with the normalisation of the data it was trained on."""

    model: ModeEncoder
    mean: NDArray[np.float32]
    std: NDArray[np.float32]
    modes: tuple[str, ...]
    config: EncoderConfig
    task: str = ""
    oracle: str = ""

    def encode_features(self, features: NDArray) -> NDArray[np.float32]:
        """Latents ``(B, latent)`` of raw relative trajectories ``(B, T, 13)`` (or one ``(T, 13)``)."""
        feats = np.asarray(features, dtype=np.float32)
        single = feats.ndim == 2
        x = torch.from_numpy(((feats[None] if single else feats) - self.mean) / self.std)
        with torch.no_grad():
            z = self.model.encode(x).numpy()
        return z[0] if single else z

    def encode(self, ref: Reference) -> NDArray[np.float32]:
        """The latent mode command ``(latent,)`` of an oracle reference."""
        return self.encode_features(reference_features(ref))

    def reconstruct(self, features: NDArray) -> NDArray[np.float32]:
        """Decoded trajectories (raw units) of raw relative trajectories ``(B, T, 13)``."""
        feats = np.asarray(features, dtype=np.float32)
        x = torch.from_numpy((feats - self.mean) / self.std)
        with torch.no_grad():
            recon, _ = self.model(x)
        return recon.numpy() * self.std + self.mean


def train_encoder(
    dataset: ModeDataset,
    config: EncoderConfig | None = None,
    *,
    on_epoch: Callable[[int, float], None] | None = None,
) -> tuple[TrainedEncoder, list[float]]:
    """Fit the auto-encoder on ``dataset`` by minimising the reconstruction MSE (normalised features).

    Returns the trained encoder and the loss of every epoch, the first entry being the loss at
    initialisation. Seeded: the same dataset and config give the same weights.
    """
    config = config or EncoderConfig()
    torch.manual_seed(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    x = torch.from_numpy(dataset.normalized())
    model = ModeEncoder(x.shape[-1], config.hidden, config.latent)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)

    def full_loss() -> float:
        with torch.no_grad():
            recon, _ = model(x)
            return float(torch.mean((recon - x) ** 2))

    history = [full_loss()]
    for epoch in range(config.epochs):
        order = torch.randperm(len(x), generator=generator)
        for start in range(0, len(x), config.batch_size):
            batch = x[order[start : start + config.batch_size]]
            recon, _ = model(batch)
            loss = torch.mean((recon - batch) ** 2)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
        history.append(full_loss())
        if on_epoch is not None:
            on_epoch(epoch, history[-1])
    model.eval()
    trained = TrainedEncoder(model, dataset.mean, dataset.std, dataset.modes, config, dataset.task, dataset.oracle)
    return trained, history


def save_encoder(path: str | os.PathLike, encoder: TrainedEncoder) -> pathlib.Path:
    """Write ``encoder`` to ``path`` atomically (a temporary file in the same folder, then a rename)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "state_dict": encoder.model.state_dict(),
        "config": asdict(encoder.config),
        "n_features": encoder.model.n_features,
        "mean": encoder.mean,
        "std": encoder.std,
        "modes": list(encoder.modes),
        "task": encoder.task,
        "oracle": encoder.oracle,
        "feature_names": list(FEATURE_NAMES),
    }
    return write_atomic(path, lambda tmp: torch.save(payload, tmp))


def load_encoder(path: str | os.PathLike) -> TrainedEncoder:
    """Read an encoder written by :func:`save_encoder`."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"path: no encoder file at {str(path)!r}")
    payload = torch.load(path, map_location="cpu", weights_only=False)
    config = EncoderConfig(**payload["config"])
    model = ModeEncoder(payload["n_features"], config.hidden, config.latent)
    model.load_state_dict(payload["state_dict"])
    model.eval()
    return TrainedEncoder(
        model,
        np.asarray(payload["mean"]),
        np.asarray(payload["std"]),
        tuple(payload["modes"]),
        config,
        payload.get("task", ""),
        payload.get("oracle", ""),
    )
