"""How well an encoder separates the modes, and its figures: the latent scatter (paper Fig. 2c) and the
reconstructions, plus the end-to-end :func:`run_encoder_study` behind ``ogmp-encoder``."""

from __future__ import annotations

import json
import pathlib
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ogmp.encoder.dataset import FEATURE_NAMES, ModeDataset, build_dataset
from ogmp.encoder.train import EncoderConfig, TrainedEncoder, save_encoder, train_encoder
from ogmp.io import save_figure, write_text
from ogmp.oracles import make_oracle

__all__ = ["nearest_neighbour_accuracy", "plot_latent", "plot_reconstructions", "run_encoder_study", "silhouette"]


def silhouette(z: np.ndarray, labels: np.ndarray) -> float:
    """Mean silhouette of ``z`` by ``labels`` (Euclidean; scikit-learn's ``silhouette_score``)."""
    from sklearn.metrics import silhouette_score

    return float(silhouette_score(z, labels, metric="euclidean"))


def nearest_neighbour_accuracy(z: np.ndarray, labels: np.ndarray) -> float:
    """Leave-one-out 1-nearest-neighbour accuracy of ``labels`` from ``z`` (Euclidean): the fraction of
    points whose nearest other point has their label. 1.0 means no point lies inside another mode's
    points, however elongated the modes are (which the silhouette penalises)."""
    from sklearn.model_selection import LeaveOneOut, cross_val_score
    from sklearn.neighbors import KNeighborsClassifier

    return float(cross_val_score(KNeighborsClassifier(n_neighbors=1), z, labels, cv=LeaveOneOut()).mean())


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_latent(z: np.ndarray, dataset: ModeDataset, title: str, path: pathlib.Path) -> pathlib.Path:
    """The latent ``z (N, d)`` of every reference, coloured by mode."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 4.5))
    for k, mode in enumerate(dataset.modes):
        pts = z[dataset.labels == k]
        ax.scatter(pts[:, 0], pts[:, 1 if z.shape[1] > 1 else 0], s=12, label=mode)
    ax.set_xlabel("z₁")
    ax.set_ylabel("z₂")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def plot_reconstructions(encoder: TrainedEncoder, dataset: ModeDataset, path: pathlib.Path) -> pathlib.Path:
    """One reference per mode against its decoding: forward and vertical CoM, vertical velocity."""
    plt = _pyplot()
    recon = encoder.reconstruct(dataset.features)
    picks = [
        int(np.flatnonzero(dataset.labels == k)[len(np.flatnonzero(dataset.labels == k)) // 2])
        for k in range(len(dataset.modes))
    ]
    fig, axes = plt.subplots(len(picks), 3, figsize=(10, 2.6 * len(picks)), squeeze=False)
    for row, i in zip(axes, picks, strict=True):
        for ax, channel in zip(row, (0, 2, 8), strict=True):
            ax.plot(dataset.features[i, :, channel], label="oracle")
            ax.plot(recon[i, :, channel], "--", label="decoded")
            ax.set_title(f"{dataset.params[i]['mode']}: {FEATURE_NAMES[channel]}")
        row[0].legend()
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)


def run_encoder_study(
    task: str,
    oracle: str,
    out: pathlib.Path,
    config: EncoderConfig,
    *,
    n_variants: int = 9,
    n_states: int = 9,
    log: Callable[[str], Any] = print,
) -> dict[str, Any]:
    """Build the dataset, train the encoder, write ``encoder.pt``, ``latent.png``, ``reconstruction.png``
    and ``summary.json`` to ``out``; returns the summary."""
    start = time.perf_counter()
    dataset = build_dataset(task, make_oracle(oracle), n_variants=n_variants, n_states=n_states, seed=config.seed)
    log(f"dataset: {len(dataset)} references {dataset.features.shape[1:]} from {oracle!r} on {task}")
    every = max(1, config.epochs // 10)

    def report(epoch: int, loss: float) -> None:
        if (epoch + 1) % every == 0:
            log(f"epoch {epoch + 1:5d}/{config.epochs}  loss {loss:.5f}")

    encoder, history = train_encoder(dataset, config, on_epoch=report)
    out.mkdir(parents=True, exist_ok=True)
    save_encoder(out / "encoder.pt", encoder)
    z = encoder.encode_features(dataset.features)
    score = silhouette(z, dataset.labels) if len(dataset.modes) > 1 else float("nan")
    nn_accuracy = nearest_neighbour_accuracy(z, dataset.labels) if len(dataset.modes) > 1 else float("nan")
    plot_latent(z, dataset, f"{task} latent modes ({oracle}); silhouette {score:.2f}", out / "latent.png")
    plot_reconstructions(encoder, dataset, out / "reconstruction.png")
    summary = {
        "task": task,
        "oracle": oracle,
        "n_references": len(dataset),
        "config": vars(config),
        "loss_initial": history[0],
        "loss_final": history[-1],
        "loss_ratio": history[0] / history[-1],
        "silhouette_by_mode": score,
        "nearest_neighbour_accuracy_by_mode": nn_accuracy,
        "seconds": time.perf_counter() - start,
    }
    write_text(out / "summary.json", json.dumps(summary, indent=2, default=str))
    return summary
