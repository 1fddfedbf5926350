"""Packaging a trained run as a shipped policy (``ogmp/policies/<name>``) with its model card.

:func:`ship_policy` evaluates the run's checkpoint in the paper's test environment, then writes the
policy folder: ``config.json`` (the run's, its encoder path made relative to the folder), ``last.pt`` (the
actor and critic weights, observation normaliser included; the optimiser state is dropped to keep it
small), ``encoder.pt`` if the policy observes a trained latent, ``action_prior.npz`` if it has an open-loop
prior, ``eval.json`` and ``MODEL_CARD.md``
(command, seed, oracle, samples, wall clock, measured metrics). Each file is written atomically.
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

__all__ = ["ship_policy"]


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
    if cfg.action_prior:  # the open-loop prior travels with the policy
        write_atomic(folder / PRIOR_FILE, lambda tmp: shutil.copyfile(cfg.action_prior, tmp))
        config["action_prior"] = PRIOR_FILE
    write_json(folder / "config.json", config)
    write_json(folder / "eval.json", summary)
    progress_file = run_dir / "progress.json"
    progress = json.loads(progress_file.read_text()) if progress_file.is_file() else {}
    if command is None and (run_dir / "command.txt").is_file():
        command = (run_dir / "command.txt").read_text().strip()
    write_text(folder / "MODEL_CARD.md", _card(name, cfg, summary, progress, command, checkpoint, saved, notes))
    return folder


def _card(name: str, cfg: Any, summary: dict[str, Any], progress: dict[str, Any], command: str | None,
          checkpoint: str, saved: dict[str, Any], notes: str) -> str:  # fmt: skip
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
    if notes:
        lines += ["", "## Notes", "", notes.strip()]
    return "\n".join(lines) + "\n"
