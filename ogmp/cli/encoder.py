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
import pathlib

from ogmp.cli.argtypes import positive_float, positive_int
from ogmp.encoder.report import run_encoder_study
from ogmp.encoder.train import EncoderConfig
from ogmp.tasks import task_names


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="ogmp-encoder", description=__doc__.split("\n")[0])
    parser.add_argument("--task", choices=task_names(), default="parkour")
    parser.add_argument("--oracle", default="prev", help="oracle name or module:Class")
    parser.add_argument("--variants", type=positive_int, default=9, help="parameter variants per mode")
    parser.add_argument("--states", type=positive_int, default=9, help="initial states per variant")
    parser.add_argument("--epochs", type=positive_int, default=2000)
    parser.add_argument("--hidden", type=positive_int, default=32)
    parser.add_argument("--latent", type=positive_int, default=2)
    parser.add_argument("--lr", type=positive_float, default=3e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/encoder"))
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    config = EncoderConfig(hidden=args.hidden, latent=args.latent, epochs=args.epochs, lr=args.lr, seed=args.seed)
    summary = run_encoder_study(
        args.task, args.oracle, args.out, config, n_variants=args.variants, n_states=args.states
    )
    print(
        f"loss {summary['loss_initial']:.4f} → {summary['loss_final']:.4f} ({summary['loss_ratio']:.1f}×), "
        f"silhouette {summary['silhouette_by_mode']:.2f}, 1-NN mode accuracy "
        f"{summary['nearest_neighbour_accuracy_by_mode']:.2f}; wrote {args.out}/"
    )


if __name__ == "__main__":
    main()
