"""Packaging a trained run as a shipped policy (``ogmp/policies/<name>``) with its model card.

:func:`ship_policy` evaluates the run's checkpoint in the paper's test environment, then writes the
policy folder: ``config.json`` (the run's, its encoder path made relative to the folder), ``last.pt`` (the
actor and critic weights, observation normaliser included; the optimiser state is dropped to keep it
small), ``encoder.pt`` if the policy observes a trained latent, ``action_prior.npz`` if it has an open-loop
prior, ``eval.json``, ``lineage.json`` (the runs that trained it: :func:`training_lineage`) and
``MODEL_CARD.md`` (command, seed, oracle, samples, wall clock, measured metrics). Each file is written
atomically. A run started from a shipped policy's checkpoint (``--init-from ogmp/policies/NAME/last.pt``)
continues that policy's lineage, also when it is shipped over the same folder.
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
from dataclasses import asdict
from typing import Any

import torch

from ogmp.io import write_atomic, write_json, write_text
from ogmp.policies import policies_root
from ogmp.train.trainer import PRIOR_FILE, RunSetupError, _read_config, evaluate

__all__ = ["LINEAGE_FILE", "ship_policy", "training_lineage"]

#: a shipped policy's record of the runs that trained it, the first first
LINEAGE_FILE = "lineage.json"


def training_lineage(run_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """The stages that trained ``run_dir``, the first first: each run that a later one started from
    (``init_from``, a checkpoint in an earlier run's directory), with its ``run_dir``, ``command`` (its
    ``command.txt``; None if absent) and its ``progress.json``'s ``iteration``, ``samples`` and
    ``wall_clock_s`` (None where not recorded). A start from a shipped policy's checkpoint takes that
    policy's recorded lineage (its ``lineage.json``). The chain stops at a checkpoint outside a run
    directory."""
    stages: list[dict[str, Any]] = []
    seen: set[pathlib.Path] = set()
    folder: pathlib.Path | None = pathlib.Path(run_dir).resolve()
    while folder is not None and folder not in seen and (folder / "config.json").is_file():
        seen.add(folder)
        if (folder / LINEAGE_FILE).is_file() and not (folder / "progress.json").is_file():  # a shipped policy
            try:
                recorded = json.loads((folder / LINEAGE_FILE).read_text())
            except (ValueError, UnicodeDecodeError):
                break
            stages += [dict(stage) for stage in reversed(recorded) if isinstance(stage, dict)]
            break
        try:
            config = json.loads((folder / "config.json").read_text())
            progress = (
                json.loads((folder / "progress.json").read_text()) if (folder / "progress.json").is_file() else {}
            )
        except (ValueError, UnicodeDecodeError):
            break
        command = (folder / "command.txt").read_text().strip() if (folder / "command.txt").is_file() else None
        stages.append({"run_dir": str(folder), "command": command,
                       **{k: progress.get(k) for k in ("iteration", "samples", "wall_clock_s")}})  # fmt: skip
        start = config.get("init_from") if isinstance(config, dict) else None
        folder = pathlib.Path(start).resolve().parent if isinstance(start, str) else None
    return stages[::-1]


def ship_policy(
    run_dir: str | os.PathLike,
    name: str,
    *,
    checkpoint: str = "last.pt",
    episodes: int = 100,
    seed: int | None = None,
    command: str | None = None,
    notes: str = "",
    root: str | os.PathLike | None = None,
) -> pathlib.Path:
    """Evaluate ``run_dir``'s ``checkpoint`` over ``episodes`` test episodes (seeded ``seed``) and write it
    as the shipped policy ``name`` (under ``root``, default the package's ``ogmp/policies``); returns the
    folder. ``command`` is the training command for the card (default: read from the run's
    ``command.txt`` if there is one)."""
    run_dir = pathlib.Path(run_dir)
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"name: expected a policy name of letters, digits and underscores, got {name!r}")
    source = run_dir / checkpoint
    if not source.is_file():
        raise RunSetupError(f"checkpoint: no file {str(source)!r}")
    cfg = _read_config(run_dir)
    lineage = training_lineage(run_dir)  # before the folder is written: the run may start from its old policy
    result = evaluate(run_dir, episodes=episodes, checkpoint=checkpoint, seed=seed)
    summary = result.summary()
    folder = pathlib.Path(root) if root is not None else policies_root()
    folder = folder / name
    folder.mkdir(parents=True, exist_ok=True)
    saved = torch.load(source, map_location="cpu", weights_only=False)
    kept = {k: v for k, v in saved.items() if "optimizer" not in k}
    write_atomic(folder / "last.pt", lambda tmp: torch.save(kept, tmp))
    config = asdict(cfg)
    encoder = config.get("env_overrides", {}).get("encoder")
    if encoder:
        write_atomic(folder / "encoder.pt", lambda tmp: shutil.copyfile(encoder, tmp))
        config["env_overrides"]["encoder"] = "encoder.pt"  # relative to the policy folder
    config["rsi_states"] = None  # training starts only; the test env does not use them
    config["init_from"] = None  # a checkpoint of this machine's; the card's lineage records where it started
    if cfg.action_prior:  # the open-loop prior travels with the policy
        write_atomic(folder / PRIOR_FILE, lambda tmp: shutil.copyfile(cfg.action_prior, tmp))
        config["action_prior"] = PRIOR_FILE
    write_json(folder / "config.json", config)
    write_json(folder / "eval.json", summary)
    write_json(folder / LINEAGE_FILE, lineage)
    progress_file = run_dir / "progress.json"
    progress = json.loads(progress_file.read_text()) if progress_file.is_file() else {}
    if command is None and (run_dir / "command.txt").is_file():
        command = (run_dir / "command.txt").read_text().strip()
    write_text(
        folder / "MODEL_CARD.md",
        _card(name, cfg, summary, progress, command, checkpoint, saved, notes, lineage),
    )
    return folder


def _card(name: str, cfg: Any, summary: dict[str, Any], progress: dict[str, Any], command: str | None,
          checkpoint: str, saved: dict[str, Any], notes: str, lineage: list[dict[str, Any]]) -> str:  # fmt: skip
    iteration = int(saved.get("iter", progress.get("iteration", -1)))
    samples = cfg.samples(iteration)
    wall = progress.get("wall_clock_s")
    if wall is None:
        wall_line = "- wall clock of training: not recorded"
    else:  # progress.json is the newest checkpoint's, which may come after the shipped one
        wall_line = f"- wall clock of training, to iteration {progress.get('iteration')}: {wall / 60:.1f} min"
    lines = [
        f"# Shipped policy `{name}`",
        "",
        f"- task: {cfg.task}; oracle: {cfg.oracle}; learner: {cfg.policy}"
        + (f" {list(cfg.mlp_hidden)}" if cfg.policy == "mlp" else f" LSTM {cfg.rnn_layers}×{cfg.rnn_hidden}"),
        f"- observation history {cfg.history}; RSI fraction {cfg.rsi_fraction}; symmetry {cfg.symmetry};"
        f" action std floor {cfg.min_std}",
        f"- seed: {cfg.seed}; checkpoint: {checkpoint} (iteration {iteration})",
        f"- samples: {samples:,} ({cfg.num_envs} worlds × {cfg.steps_per_env} steps per iteration)",
        wall_line,
        f"- command: `{command}`" if command else "- command: not recorded",
        "",
        f"## Measured ({summary['episodes']} test episodes, `ogmp-eval --policy {name}`)",
        "",
        "| metric | value |",
        "|---|---|",
    ]
    lines += [f"| {k} | {v:.3f} |" if isinstance(v, float) else f"| {k} | {v} |" for k, v in summary.items()]
    if len(lineage) > 1:  # a chain of runs, each started from the one before (init_from)
        total_samples = sum(stage["samples"] or 0 for stage in lineage)
        total_wall = sum(stage["wall_clock_s"] or 0.0 for stage in lineage)
        head = f"## Training lineage ({len(lineage)} runs, each from a checkpoint of the one before: its `--init-from`)"
        lines += ["", head, "",
                  f"In all: {total_samples:,} samples, {total_wall / 60:.1f} min of training wall clock.", "",
                  "| run | iterations | samples | wall clock | command |", "|---|---|---|---|---|"]  # fmt: skip
        for stage in lineage:
            wall = "" if stage["wall_clock_s"] is None else f"{stage['wall_clock_s'] / 60:.1f} min"
            lines.append(f"| {pathlib.Path(stage['run_dir']).name} | {stage['iteration']} | {stage['samples']} | {wall}"
                         f" | `{(stage['command'] or 'not recorded').replace(chr(10), '`, then `')}` |")  # fmt: skip
    if notes:
        lines += ["", "## Notes", "", notes.strip()]
    return "\n".join(lines) + "\n"
