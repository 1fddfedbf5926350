"""``ogmp-distill``: a dive policy distilled from the predictive-sampling expert (behaviour cloning, then
DAgger rounds), with every ``ogmp-train`` flag for the policy and the environment; the run directory it
writes is one that ``ogmp-eval --run-dir`` evaluates and ``ogmp-train --init-from`` fine-tunes."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pathlib
import shlex
import sys

from ogmp.cli.argtypes import non_negative_int, positive_float, positive_int
from ogmp.cli.train import build_parser, config_from_args

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    """``ogmp-distill --task dive --policy mlp ... --expert-episodes 48 --dagger-rounds 2``"""
    parser = build_parser("ogmp-distill", "Distil the predictive-sampling expert into a dive policy.")
    group = parser.add_argument_group("distillation (ogmp.train.distill, ogmp.train.predictive)")
    group.add_argument("--expert-episodes", type=non_negative_int, default=48, help="expert episodes for cloning")
    group.add_argument("--dagger-rounds", type=non_negative_int, default=2)
    group.add_argument("--dagger-episodes", type=positive_int, default=32, help="policy-driven episodes per round")
    group.add_argument("--data", type=pathlib.Path, nargs="+", default=[], help="expert episodes (.npz) to add")
    group.add_argument(
        "--continuation", action="store_true",
        help="the expert's episodes run height by height per direction, each warm-started on the last landed one",
    )  # fmt: skip
    group.add_argument("--all-episodes", action="store_true", help="also fit the expert's episodes that fell")
    group.add_argument("--no-mirror", action="store_true", help="do not add the mirrored samples")
    group.add_argument(
        "--scheme", choices=("dagger", "improve"), default="dagger",
        help="rounds after the first: the policy drives and the expert labels (dagger), or the expert plans "
        "residuals on the policy and drives (improve)",
    )  # fmt: skip
    group.add_argument("--expert-share", type=float, default=0.0, help="DAgger's β (expert step probability)")
    group.add_argument("--action-noise", type=float, default=0.0, help="[rad] noise on the expert's own actions (DART)")
    group.add_argument("--policy-weight", type=positive_int, default=1, help="weight of the policy-driven samples")
    group.add_argument("--fit-epochs", type=positive_int, default=300)
    group.add_argument("--fit-batch", type=positive_int, default=512)
    group.add_argument("--fit-learning-rate", type=positive_float, default=1e-3)
    group.add_argument("--plan-samples", type=positive_int, default=32)
    group.add_argument("--plan-horizon", type=positive_int, default=36, help="control steps")
    group.add_argument("--plan-every", type=positive_int, default=2, help="re-plan every N control steps")
    group.add_argument("--plan-sigma", type=positive_float, default=0.15, help="perturbation std [rad]")
    group.add_argument("--plan-batch", type=positive_int, default=8, help="episodes planned at once")
    group.add_argument("--distill-eval", type=non_negative_int, default=40, help="test episodes after each round")
    args = parser.parse_args(argv)
    cfg, run_dir = config_from_args(args, parser)
    if args.resume:
        parser.error("--resume: a distillation starts afresh (give the earlier episodes with --data)")
    from ogmp.train.distill import DistillSettings, distill
    from ogmp.train.predictive import PredictiveSampling, load_episodes

    try:
        settings = DistillSettings(
            episodes=args.expert_episodes, dagger_rounds=args.dagger_rounds, dagger_episodes=args.dagger_episodes,
            only_flipped=not args.all_episodes, mirror=not args.no_mirror, epochs=args.fit_epochs,
            batch_size=args.fit_batch, learning_rate=args.fit_learning_rate, batch=args.plan_batch,
            eval_episodes=args.distill_eval, seed=args.seed, expert_share=args.expert_share,
            action_noise=args.action_noise, policy_weight=args.policy_weight, scheme=args.scheme,
            continuation=args.continuation,
        )  # fmt: skip
        expert = PredictiveSampling(
            samples=args.plan_samples, horizon=args.plan_horizon, replan_every=args.plan_every,
            sigma=args.plan_sigma, seed=args.seed,
        )  # fmt: skip
        data = [e for path in args.data for e in load_episodes(path)]
    except ValueError as err:
        parser.error(str(err))
    from ogmp.cli.presets import expand_preset
    from ogmp.train.trainer import RunSetupError

    # a --preset written out, as ogmp-train records it
    command = "ogmp-distill " + shlex.join(expand_preset(list(sys.argv[1:] if argv is None else argv))[0])
    try:
        last = distill(cfg, run_dir, settings, expert, command=command, data=data)
    except (RunSetupError, ValueError) as err:
        parser.error(str(err))
    print(f"wrote {last}")
