"""The skills issue's ablation at equal wall clock: every row trains a dive policy for the same budget of
wall clock (``ogmp-train --time-budget``), one row at a time, then evaluates its last checkpoint over the
stratified test episodes (``ogmp-eval``: 25 per direction, platform heights U[1.0, 1.75] m), and the table
of flips landed and test return is written with the command of every row.

    python examples/ablation.py --budget 1200 --seeds 0 1 --out runs/ablation
        [--rows paper rsi mlp symmetry skills light lean prior lean_prior flight flight_mirror]
        [--oracles li lqr prev mpc --chosen skills [--search-priors]]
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

``--oracles`` then trains the ``--chosen`` row once per oracle (seed ``--seeds[0]``). The shipped prior was
searched against prev's reference; with ``--search-priors`` a chosen row that trains on it gets, for every
oracle of ``--oracles`` (prev included), a prior searched against that oracle's own reference first, in the
row's task configuration and with the shipped prior's search settings (``PRIOR_SEARCH``, the heights and
directions of its card, less its 15-s second pass at 1.75 m; 1.5-3 min each, in the table's ``prior
search`` column, where ``shipped`` marks a row on the shipped prior): ``prior_ORACLE.npz`` in ``--out``,
its run directory ``ROW_ownprior_ORACLE_sSEED``.
A row whose evaluation (``eval_last.json`` in its run directory) exists is not run again, so an interrupted ablation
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
import time
from dataclasses import replace

from ogmp.cli import eval_main, train_main
from ogmp.cli.train import build_parser, config_from_args
from ogmp.io import write_json, write_text
from ogmp.policies import policy_dir
from ogmp.train.open_loop import PriorSearch, build_prior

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
# the shipped prior's search (its model card: examples/open_loop_prior.py --objective takeoff --span 12
# --rollout-steps 14 --samples 48 --elites 6 --iterations 40 --n-heights 1 --symmetric --heights 1.0 1.25 1.5
# 1.75 --directions front back left --descending); right flips are the left ones mirrored
PRIOR_SEARCH = PriorSearch(samples=48, elites=6, iterations=40, span=12, rollout_steps=14, n_heights=1,
                           symmetric=None, objective="takeoff")  # fmt: skip
PRIOR_HEIGHTS = (1.0, 1.25, 1.5, 1.75)
PRIOR_DIRECTIONS = ("front", "back", "left")
COMMON = ["--task", "dive", "--iterations", "100000", "--save-interval", "50", "--eval-episodes", "0"]
COLUMNS = (
    "return_mean",
    "length_mean",
    "flips_landed",
    *(f"flips_landed_{d}" for d in ("front", "back", "left", "right")),
    "landed_upright",
    "flip_turn_mean",
)


def own_prior_flags(flags: list[str], prior: pathlib.Path) -> list[str]:
    """``flags`` with the shipped prior's path replaced by ``prior``'s (``ValueError`` if they have none)."""
    if str(SHIPPED_PRIOR) not in flags:
        raise ValueError(f"--search-priors: the row trains on no shipped prior (its flags: {shlex.join(flags)})")
    return [str(prior) if flag == str(SHIPPED_PRIOR) else flag for flag in flags]


def search_prior(out: pathlib.Path, flags: list[str], oracle: str) -> tuple[pathlib.Path, float]:
    """The take-off prior of ``oracle`` in the task configuration of ``flags`` (``PRIOR_SEARCH``), written to
    ``out/prior_ORACLE.npz`` unless it is there; its path and the search's wall clock [s] (from its record)."""
    path, record = out / f"prior_{oracle}.npz", out / f"prior_{oracle}.json"
    if not (path.is_file() and record.is_file()):
        parser = build_parser()
        train_config = config_from_args(parser.parse_args([*COMMON, *flags, "--oracle", oracle]), parser)[0]
        config = replace(train_config.task_config(), action_prior=None, prior_exclusive=False)
        started = time.monotonic()
        prior, results = build_prior(config, PRIOR_HEIGHTS, PRIOR_DIRECTIONS, PRIOR_SEARCH, descending=True)
        seconds = time.monotonic() - started
        prior.save(path)
        write_json(record, {"oracle": oracle, "seconds": seconds, "search": PRIOR_SEARCH.__dict__,
                            "scores": {f"{d} {h:g}": r.score for (d, h), r in results.items()}})  # fmt: skip
        print(f"prior for {oracle}: {seconds:.0f} s, {path}", flush=True)
    return path, float(json.loads(record.read_text())["seconds"])


def run_row(out: pathlib.Path, name: str, flags: list[str], oracle: str, seed: int, budget: float,
            episodes: int, *, tag: str = "", prior_search_s: float = 0.0) -> dict:  # fmt: skip
    """Train and evaluate one row (unless its evaluation exists); its result with the commands."""
    run_dir = out / f"{name}{tag}_{oracle}_s{seed}"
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
        "row": name + (" (own prior)" if tag else ""), "oracle": oracle, "seed": seed, "samples": progress["samples"],
        "prior_search_s": prior_search_s, "shipped_prior": str(SHIPPED_PRIOR) in flags,
        "wall_clock_s": progress["wall_clock_s"], **json.loads(result.read_text()),
        "command": "ogmp-train " + shlex.join(train_args) + " && ogmp-eval " + shlex.join(eval_args),
    }  # fmt: skip


def table(rows: list[dict], budget: float) -> str:
    """The ablation table (markdown): one line per row and seed, its command below the table."""
    head = ["row", "oracle", "seed", "samples", "wall clock [min]", "prior search [min]", *COLUMNS]
    lines = [f"Dive ablation, {budget:g} s ({budget / 60:.1f} min) of wall clock per row.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]  # fmt: skip
    for r in rows:
        search = "shipped" if r["shipped_prior"] else "–"  # prev's prior, searched before; or no prior
        if r["prior_search_s"]:
            search = f"{r['prior_search_s'] / 60:.1f}"
        values = [r["row"], r["oracle"], str(r["seed"]), f"{r['samples']:,}", f"{r['wall_clock_s'] / 60:.1f}",
                  search]  # fmt: skip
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
    parser.add_argument(
        "--search-priors", action="store_true", help="--oracles: a take-off prior searched per oracle's reference"
    )
    parser.add_argument("--episodes", type=int, default=100, help="test episodes per row")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/ablation"))
    parser.add_argument("--extra", default="", help="flags added to every row's ogmp-train (one string)")
    args = parser.parse_args(argv)
    if not args.budget > 0 or args.episodes < 1:
        parser.error(f"--budget must be positive and --episodes at least 1, got {args.budget!r}, {args.episodes!r}")
    args.out.mkdir(parents=True, exist_ok=True)
    if args.search_priors and args.oracles:  # before anything runs: a row without the prior is refused now
        try:
            own_prior_flags(ROWS[args.chosen], SHIPPED_PRIOR)
        except ValueError as err:
            parser.error(f"{err} (--chosen {args.chosen})")
    plan = [(name, args.oracle, seed, False) for name in args.rows for seed in args.seeds]
    plan += [(args.chosen, oracle, args.seeds[0], args.search_priors) for oracle in args.oracles]
    done: list[dict] = []
    for name, oracle, seed, own_prior in plan:
        flags = [*ROWS[name], *shlex.split(args.extra)]
        options = {}
        if own_prior:
            prior, seconds = search_prior(args.out, flags, oracle)
            flags = own_prior_flags(flags, prior)
            options = {"tag": "_ownprior", "prior_search_s": seconds}
        done.append(run_row(args.out, name, flags, oracle, seed, args.budget, args.episodes, **options))
        write_text(args.out / "ablation.md", table(done, args.budget))
    print(table(done, args.budget))


if __name__ == "__main__":
    main()
