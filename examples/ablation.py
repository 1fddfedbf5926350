"""The skills issue's ablation at equal wall clock: every row trains a dive policy for the same budget of
wall clock (``ogmp-train --time-budget``), one row at a time, then evaluates its last checkpoint over the
stratified test episodes (``ogmp-eval``: 25 per direction, platform heights U[1.0, 1.75] m), and the table
of flips landed and test return is written with the command of every row.

    python examples/ablation.py --budget 1200 --seeds 0 1 --out runs/ablation
        [--rows paper rsi mlp symmetry skills light lean prior lean_prior flight flight_mirror]
        [--oracles li lqr prev mpc --chosen skills]
        [--episodes 100]
        [--extra "--platform-heights 1.0 1.4"]

Rows, each adding to the one before up to ``skills`` (the issue's order; rsl_rl's symmetry needs a
feed-forward learner, so the mirror row comes after the MLP one):

* ``paper``: the paper's learner and rules (LSTM 2×128, action std 0.13, here a floor under the learned
  one, Eq. 12's ends, no RSI);
* ``rsi``: + reference state initialisation over half the episodes (the world's reference reused up to 3×);
* ``mlp``: the feed-forward learner instead of the LSTM (MLP 256×256, observation normalisation, a
  2-step history; 5 epochs, learning rate 3e-4, 64 × 32 samples per iteration);
* ``symmetry``: + mirror augmentation;
* ``skills``: + the shipped dive policy's training flags, in one run from scratch instead of its chain:
  the action offset from the reference's leg pose, the straight landing pose, a grace of 6 / 60 steps
  around contact changes, the later, softer landing timing, RSI over the whole flip with its momentum,
  the whole body's angular-momentum reward, the actor starting at the reference (zero output), the
  action std from 0.05 floored at 0.02, 64 × 24 samples per iteration, the adaptive learning rate;
* ``light``: the skills row with a lighter learner, MLP 128×128 and 3 PPO epochs (the throughput goal's
  candidate: ``benchmarks/train.py`` measured it at 0.81 of the env's rate, the 256×256 5-epoch one at
  0.46-0.62); ``light`` and ``prior`` each branch off ``skills``;
* ``lean``: the light row without the mirror augmentation and with 2 PPO mini-batches instead of 4 (half
  the update's samples, half its optimiser steps): the learner that became ``ogmp-train``'s default;
* ``prior``: the skills row with the shipped policy's open-loop take-off prior (``ogmp/policies/dive/action_prior.npz``,
  searched against prev's flight state), driving alone over the stance (``--prior-exclusive``);
* ``lean_prior``: the lean row with that prior;
* ``flight``: the lean_prior row with RSI over 80 % of the episodes, drawn over the late stance, the flight
  and the touchdown (``--rsi 0.8 --rsi-window 0.2 0.42``; the other 20 % start at the true start, where
  the prior takes off);
* ``flight_mirror``: the flight row with the mirror augmentation (``--symmetry augment``): the recipe of
  ``ogmp-train --preset dive-flight`` (less its Polyak average, which the row's ``last.pt`` does not use).

``--oracles`` then trains the ``--chosen`` row once per oracle (seed ``--seeds[0]``). A row whose
evaluation (``eval_last.json`` in its run directory) exists is not run again, so an interrupted ablation
resumes where it stopped (an evaluation that lacks a column of the table is run again, the training not);
``ablation.md`` in ``--out`` holds the table, rewritten after every row.
Timed rows own the machine: run nothing beside them.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import pathlib
import shlex

from ogmp.cli import eval_main, train_main
from ogmp.io import write_text
from ogmp.policies import policy_dir

SHIPPED_PRIOR = policy_dir("dive") / "action_prior.npz"
# the paper's learner (ogmp.train.trainer.PAPER_LEARNER, spelt out: the default learner is another) and its
# std, 0.13 (a floor here)
PAPER = ["--policy", "lstm", "--history", "0", "--epochs", "8", "--mini-batches", "4", "--learning-rate", "1e-4",
         "--lr-schedule", "fixed"]  # fmt: skip
ROWS: dict[str, list[str]] = {"paper": ["--min-std", "0.13", *PAPER]}
ROWS["rsi"] = [*ROWS["paper"], "--rsi", "0.5", "--rsi-reuse", "3"]
ROWS["mlp"] = [*ROWS["rsi"], "--policy", "mlp", "--mlp-hidden", "256", "256", "--history", "2", "--epochs", "5",
               "--learning-rate", "3e-4", "--steps-per-env", "32"]  # fmt: skip
ROWS["symmetry"] = [*ROWS["mlp"], "--symmetry", "augment"]
ROWS["skills"] = [*ROWS["symmetry"], "--action-offset", "reference", "--landing-pose", "straight",
                  "--transition-grace", "6", "60", "--timing", "flip_landing=1.5", "flip_landing_stroke=0.05",
                  "--rsi-window", "0", "0.42", "--rsi-momentum-scale", "1", "1", "--reward",
                  "angular_momentum_weight=0.5", "angular_momentum_scale=0.5", "--zero-init-actor",
                  "--init-std", "0.05", "--min-std", "0.02", "--steps-per-env", "24",
                  "--lr-schedule", "adaptive"]  # fmt: skip
ROWS["light"] = [*ROWS["skills"], "--mlp-hidden", "128", "128", "--epochs", "3"]
ROWS["lean"] = [*ROWS["light"], "--symmetry", "none", "--mini-batches", "2"]
ROWS["prior"] = [*ROWS["skills"], "--action-prior", str(SHIPPED_PRIOR), "--prior-exclusive"]
ROWS["lean_prior"] = [*ROWS["lean"], "--action-prior", str(SHIPPED_PRIOR), "--prior-exclusive"]
ROWS["flight"] = [*ROWS["lean_prior"], "--rsi", "0.8", "--rsi-window", "0.2", "0.42"]
ROWS["flight_mirror"] = [*ROWS["flight"], "--symmetry", "augment"]
COMMON = ["--task", "dive", "--iterations", "100000", "--save-interval", "50", "--eval-episodes", "0"]
COLUMNS = (
    "return_mean",
    "length_mean",
    "flips_landed",
    *(f"flips_landed_{d}" for d in ("front", "back", "left", "right")),
    "landed_upright",
    "flip_turn_mean",
)


def run_row(out: pathlib.Path, name: str, flags: list[str], oracle: str, seed: int, budget: float,
            episodes: int) -> dict:  # fmt: skip
    """Train and evaluate one row (unless its evaluation exists); its result with the commands."""
    run_dir = out / f"{name}_{oracle}_s{seed}"
    train_args = [*COMMON, "--oracle", oracle, *flags, "--seed", str(seed), "--time-budget", f"{budget:g}",
                  "--run-dir", str(run_dir)]  # fmt: skip
    eval_args = ["--run-dir", str(run_dir), "--episodes", str(episodes)]
    result = run_dir / "eval_last.json"
    if not result.is_file():
        train_main(train_args)
        eval_main(eval_args)
    elif not set(COLUMNS) <= set(json.loads(result.read_text())):  # evaluated by an older ogmp: again
        eval_main(eval_args)
    progress = json.loads((run_dir / "progress.json").read_text())
    return {
        "row": name, "oracle": oracle, "seed": seed, "samples": progress["samples"],
        "wall_clock_s": progress["wall_clock_s"], **json.loads(result.read_text()),
        "command": "ogmp-train " + shlex.join(train_args) + " && ogmp-eval " + shlex.join(eval_args),
    }  # fmt: skip


def table(rows: list[dict], budget: float) -> str:
    """The ablation table (markdown): one line per row and seed, its command below the table."""
    head = ["row", "oracle", "seed", "samples", "wall clock [min]", *COLUMNS]
    lines = [f"Dive ablation, {budget:g} s ({budget / 60:.1f} min) of wall clock per row.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]  # fmt: skip
    for r in rows:
        values = [r["row"], r["oracle"], str(r["seed"]), f"{r['samples']:,}", f"{r['wall_clock_s'] / 60:.1f}"]
        values += [f"{r.get(c, float('nan')):.3f}" for c in COLUMNS]
        lines.append("| " + " | ".join(values) + " |")
    lines += ["", "Commands:", ""] + [
        f"- {r['row']} / {r['oracle']} / seed {r['seed']}: `{r['command']}`" for r in rows
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--budget", type=float, default=1200.0, help="wall clock per row [s]")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--rows", nargs="*", default=list(ROWS), choices=list(ROWS))
    parser.add_argument("--oracles", nargs="*", default=[], help="train the --chosen row once per oracle")
    parser.add_argument("--chosen", default="skills", choices=list(ROWS))
    parser.add_argument("--oracle", default="prev", help="the oracle of the --rows")
    parser.add_argument("--episodes", type=int, default=100, help="test episodes per row")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/ablation"))
    parser.add_argument("--extra", default="", help="flags added to every row's ogmp-train (one string)")
    args = parser.parse_args(argv)
    if not args.budget > 0 or args.episodes < 1:
        parser.error(f"--budget must be positive and --episodes at least 1, got {args.budget!r}, {args.episodes!r}")
    args.out.mkdir(parents=True, exist_ok=True)
    plan = [(name, args.oracle, seed) for name in args.rows for seed in args.seeds]
    plan += [(args.chosen, oracle, args.seeds[0]) for oracle in args.oracles]
    done: list[dict] = []
    for name, oracle, seed in plan:
        flags = [*ROWS[name], *shlex.split(args.extra)]
        done.append(run_row(args.out, name, flags, oracle, seed, args.budget, args.episodes))
        write_text(args.out / "ablation.md", table(done, args.budget))
    print(table(done, args.budget))


if __name__ == "__main__":
    main()
