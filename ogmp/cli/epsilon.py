"""``ogmp-epsilon``: estimate ε for one or more oracles on a task (table, JSON and a plot).

ogmp-epsilon --task dive --oracle li lqr prev mpc --per-mode 8 --out runs/epsilon
ogmp-epsilon --task parkour --oracle mypackage.oracles:MyOracle
ogmp-epsilon --task dive --rollout runs/dive_prev        # rollout-based, from a trained policy
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import pathlib

from ogmp.analysis.plots import plot_estimates
from ogmp.cli.argtypes import positive_int
from ogmp.tasks import task_names

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="ogmp-epsilon", description="Estimate an oracle's ε (paper Sec. II-A).")
    parser.add_argument("--task", choices=task_names(), default="dive")
    parser.add_argument("--oracle", nargs="+", default=["prev"], help="li, lqr, prev, mpc or module:Class")
    parser.add_argument("--per-mode", type=positive_int, default=8, help="sampled task variants per mode")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--weights", type=float, nargs=3, default=None, help="W over base (x, y, z); task default")
    parser.add_argument("--orientation-weight", type=float, default=0.0, help="weight on the rotation angle²")
    parser.add_argument("--rollout", type=pathlib.Path, default=None, help="a run directory: rollout-based ε̂")
    parser.add_argument("--episodes", type=positive_int, default=20, help="rollout episodes (with --rollout)")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/epsilon"))
    args = parser.parse_args(argv)

    if args.rollout is not None:
        from ogmp.analysis.rollout_epsilon import policy_controller, rollout_epsilon
        from ogmp.train.trainer import RunSetupError, load_policy

        try:
            _, _, cfg = load_policy(args.rollout, num_envs=1)
        except RunSetupError as err:  # a missing or unreadable run directory or checkpoint, named
            parser.error(str(err))
        task = cfg.task_config()
        controller = policy_controller(args.rollout)
        args.out.mkdir(parents=True, exist_ok=True)
        result = rollout_epsilon(task, controller, episodes=args.episodes, seed=args.seed, weights=args.weights)
        print(result.table())
        path = result.save(args.out / f"rollout_{task.task}_{task.oracle}.json")
        print(f"wrote {path}")
        return

    from ogmp.analysis.epsilon import epsilon_filename, estimate_epsilon
    from ogmp.oracles import make_oracle

    try:
        oracles = {name: make_oracle(name) for name in args.oracle}
    except ValueError as err:  # an unknown oracle or bad options, named
        parser.error(str(err))
    args.out.mkdir(parents=True, exist_ok=True)
    estimates = []
    for name, oracle in oracles.items():
        est = estimate_epsilon(
            oracle,
            args.task,
            n_per_mode=args.per_mode,
            weights=args.weights,
            orientation_weight=args.orientation_weight,
            seed=args.seed,
            progress=True,
        )
        print(est.table())
        path = est.save(args.out / epsilon_filename(args.task, name))
        print(f"wrote {path} ({est.seconds:.0f} s)")
        estimates.append(est)
    if len(estimates) > 1:
        print(f"\n{'oracle':>10} {'ε̂ mean':>9} {'95% CI':>19} {'max':>8}")
        for est in estimates:
            s = est.overall
            print(f"{est.oracle:>10} {s['mean']:9.4f} [{s['ci_low']:8.4f}, {s['ci_high']:8.4f}] {s['max']:8.4f}")
    figure = plot_estimates(estimates, args.out / f"epsilon_{args.task}.png")
    print(f"wrote {figure}")


if __name__ == "__main__":
    main()
