"""A resumable grid of training runs over any :class:`~ogmp.train.TrainConfig` fields, each trained and then
evaluated in the test environment; what the ρ sweep and the hyperparameter studies are made of.

>>> from ogmp.analysis.grid import run_grid                                           # doctest: +SKIP
>>> records = run_grid({"task": "dive", "iterations": 50}, {"rho": [0.1, 0.4], "seed": [0, 1]}, "runs/g")

Each point is one run directory under ``out_dir``; a finished point writes ``trial.json`` there
(atomically: its configuration fields, the evaluation summary, samples and seconds) and a grid run again
over the same directory reuses it. Points run one after another, in a process pool (``workers > 1``) or
as Ray Tune trials (``backend="ray"``, so that a cluster can take the grid).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import pathlib
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ogmp.io import safe_name, write_json

__all__ = ["grid_points", "point_name", "run_grid", "run_point"]


def grid_points(base: Mapping[str, Any], axes: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Every combination of the ``axes`` values over the ``base`` fields, the last axis varying fastest."""
    for name, values in axes.items():
        if not isinstance(values, Sequence) or isinstance(values, str) or not values:
            raise ValueError(f"axes.{name}: expected a non-empty list of values, got {values!r}")
    names = list(axes)
    return [{**base, **dict(zip(names, combo, strict=True))} for combo in itertools.product(*axes.values())]


def point_name(point: Mapping[str, Any], axes: Sequence[str]) -> str:
    """A file-safe run directory name from a point's axis values (``rho0.1_seed0``)."""
    return "_".join(f"{name}{safe_name(f'{point[name]:g}' if isinstance(point[name], float) else str(point[name]))}"
                    for name in axes)  # fmt: skip


def run_point(spec: dict[str, Any]) -> dict[str, Any]:
    """Train and evaluate one point: ``spec`` holds ``fields`` (TrainConfig fields), ``run_dir``, ``episodes``
    (test episodes) and ``torch_threads``; reuses a finished ``trial.json``."""
    run_dir = pathlib.Path(spec["run_dir"])
    done = run_dir / "trial.json"
    if done.is_file():
        return json.loads(done.read_text())
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import torch

    from ogmp.train import TrainConfig, evaluate, train

    torch.set_num_threads(int(spec.get("torch_threads", 1)))
    fields = dict(spec["fields"])
    if "mini_batches" not in fields:  # the default count, or the largest that divides a smaller number of worlds
        fields["mini_batches"] = math.gcd(TrainConfig.mini_batches, int(fields.get("num_envs", TrainConfig.num_envs)))
    fields.setdefault("save_interval", max(int(fields.get("iterations", TrainConfig.iterations)), 1))
    cfg = TrainConfig(**fields)
    start = time.perf_counter()
    train(cfg, run_dir, resume=(run_dir / "last.pt").is_file())
    episodes = int(spec["episodes"])
    summary = evaluate(run_dir, episodes=episodes, num_envs=min(episodes, 10)).summary()
    record = {
        "fields": fields,
        "run_dir": str(run_dir),
        "summary": summary,
        "samples": cfg.iterations * cfg.num_envs * cfg.steps_per_env,
        "seconds": time.perf_counter() - start,
    }
    write_json(done, record)
    return record


def _ray_point(config: dict[str, Any]) -> None:  # pragma: no cover - runs inside Ray workers
    from ray import tune

    tune.report({"record": json.dumps(run_point(config["spec"]))})


def run_grid(
    base: Mapping[str, Any],
    axes: Mapping[str, Sequence[Any]],
    out_dir: str | os.PathLike,
    *,
    episodes: int = 20,
    backend: str = "local",
    workers: int = 1,
    name: Callable[[dict[str, Any]], str] | None = None,
    on_record: Callable[[dict[str, Any]], Any] | None = None,
) -> list[dict[str, Any]]:
    """Train and evaluate every point of ``base × axes`` under ``out_dir``; returns the records in grid order.

    ``name`` gives a point's run directory name (default :func:`point_name` over the axes); ``on_record``
    is called with each record as it is known (local backends)."""
    if backend not in ("local", "ray"):
        raise ValueError(f"backend: expected 'local' or 'ray', got {backend!r}")
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers: must be a positive integer, got {workers!r}")
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes: must be a positive integer, got {episodes!r}")
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = name or (lambda point: point_name(point, list(axes)))
    specs = [
        {"fields": point, "run_dir": str((out / names(point)).resolve()), "episodes": episodes}
        for point in grid_points(base, axes)
    ]
    if backend == "ray":
        return _run_ray(specs, out, workers)
    if workers == 1:
        records = []
        for spec in specs:
            records.append(run_point(spec))
            if on_record is not None:
                on_record(records[-1])
        return records
    import concurrent.futures
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        records = list(pool.map(run_point, specs))
    for record in records:
        if on_record is not None:
            on_record(record)
    return records


def _run_ray(specs: list[dict[str, Any]], out: pathlib.Path, workers: int) -> list[dict[str, Any]]:
    try:
        from ray import tune
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ValueError("backend: 'ray' needs Ray Tune: pip install 'ogmp[ray]'") from exc
    tuner = tune.Tuner(
        tune.with_resources(_ray_point, {"cpu": 1}),
        param_space={"spec": tune.grid_search(specs)},
        tune_config=tune.TuneConfig(max_concurrent_trials=max(workers, 1)),
        run_config=tune.RunConfig(storage_path=str(out.resolve() / "ray"), name="grid"),
    )
    grid = tuner.fit()
    records = []
    for res in grid:
        if res.error:
            raise RuntimeError(f"ray trial failed: {res.error}")
        records.append(json.loads(res.metrics["record"]))
    order = {s["run_dir"]: i for i, s in enumerate(specs)}
    return sorted(records, key=lambda r: order[r["run_dir"]])
