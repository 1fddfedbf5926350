"""``ogmp-encoder``: build the oracle dataset, train the mode encoder, save it and its figures.

    ogmp-encoder --task parkour --oracle prev --epochs 2000 --out runs/encoder_parkour

Writes ``encoder.pt`` (atomically), ``latent.png`` (the latent points coloured by mode, paper Fig. 2c),
``reconstruction.png`` (trajectories and their decodings) and ``summary.json`` (losses, the silhouette
score of the latent by mode label and its leave-one-out 1-nearest-neighbour mode accuracy).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import pathlib
import time

import numpy as np

from ogmp.encoder.dataset import FEATURE_NAMES, build_dataset
from ogmp.encoder.train import EncoderConfig, save_encoder, train_encoder
from ogmp.io import save_figure, write_text
from ogmp.oracles import make_oracle
from ogmp.tasks import task_names


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="ogmp-encoder", description=__doc__.split("\n")[0])
    parser.add_argument("--task", choices=task_names(), default="parkour")
    parser.add_argument("--oracle", default="prev", help="oracle name or module:Class")
    parser.add_argument("--variants", type=int, default=9, help="parameter variants per mode")
    parser.add_argument("--states", type=int, default=9, help="initial states per variant")
    parser.add_argument("--epochs", type=int, default=2000)
    parser.add_argument("--hidden", type=int, default=32)
    parser.add_argument("--latent", type=int, default=2)
    parser.add_argument("--lr", type=float, default=3e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/encoder"))
    return parser.parse_args(argv)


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


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    start = time.perf_counter()
    oracle = make_oracle(args.oracle)
    dataset = build_dataset(args.task, oracle, n_variants=args.variants, n_states=args.states, seed=args.seed)
    print(f"dataset: {len(dataset)} references {dataset.features.shape[1:]} from {args.oracle!r} on {args.task}")
    config = EncoderConfig(hidden=args.hidden, latent=args.latent, epochs=args.epochs, lr=args.lr, seed=args.seed)
    every = max(1, args.epochs // 10)

    def report(epoch: int, loss: float) -> None:
        if (epoch + 1) % every == 0:
            print(f"epoch {epoch + 1:5d}/{args.epochs}  loss {loss:.5f}")

    encoder, history = train_encoder(dataset, config, on_epoch=report)
    args.out.mkdir(parents=True, exist_ok=True)
    save_encoder(args.out / "encoder.pt", encoder)
    z = encoder.encode_features(dataset.features)
    score = silhouette(z, dataset.labels) if len(dataset.modes) > 1 else float("nan")
    nn_accuracy = nearest_neighbour_accuracy(z, dataset.labels) if len(dataset.modes) > 1 else float("nan")

    fig, ax = plt.subplots(figsize=(5, 4.5))
    for k, mode in enumerate(dataset.modes):
        pts = z[dataset.labels == k]
        ax.scatter(pts[:, 0], pts[:, 1 if z.shape[1] > 1 else 0], s=12, label=mode)
    ax.set_xlabel("z₁")
    ax.set_ylabel("z₂")
    ax.set_title(f"{args.task} latent modes ({args.oracle}); silhouette {score:.2f}")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, args.out / "latent.png", dpi=110)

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
    save_figure(fig, args.out / "reconstruction.png", dpi=100)

    summary = {
        "task": args.task,
        "oracle": args.oracle,
        "n_references": len(dataset),
        "config": vars(config),
        "loss_initial": history[0],
        "loss_final": history[-1],
        "loss_ratio": history[0] / history[-1],
        "silhouette_by_mode": score,
        "nearest_neighbour_accuracy_by_mode": nn_accuracy,
        "seconds": time.perf_counter() - start,
    }
    write_text(args.out / "summary.json", json.dumps(summary, indent=2, default=str))
    print(
        f"loss {history[0]:.4f} → {history[-1]:.4f} ({summary['loss_ratio']:.1f}×), silhouette {score:.2f}, "
        f"1-NN mode accuracy {nn_accuracy:.2f}; wrote {args.out}/"
    )


if __name__ == "__main__":
    main()
