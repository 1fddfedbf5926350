"""``ogmp-train``: oracle-guided PPO on a task environment (argparse, then :func:`ogmp.train.train`)."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import pathlib

from ogmp.cli.argtypes import (
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
    reward_item,
    timing_item,
    track_item,
    unit_fraction,
)
from ogmp.cli.presets import PRESETS, expand_preset
from ogmp.envs.core import ACTION_OFFSETS, DIRECTION_CODES, FLIGHT_POSES, LANDING_POSES, OBSERVATION_PARTS
from ogmp.io import safe_name
from ogmp.tasks import task_names

__all__ = ["build_parser", "config_from_args", "main"]


def _observations(text: str) -> tuple[str, ...]:
    parts = tuple(p for p in text.split(",") if p)
    unknown = set(parts) - set(OBSERVATION_PARTS)
    if unknown:
        raise argparse.ArgumentTypeError(f"--obs: unknown part(s) {sorted(unknown)}; choose from {OBSERVATION_PARTS}")
    return parts


def _rho(text: str) -> float | str:
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of metres or 'auto', got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive finite number of metres, got {text!r}")
    return value


def _train_defaults():
    from ogmp.train.trainer import TrainConfig

    return TrainConfig()


def _learners() -> tuple[dict, dict]:
    from ogmp.train.trainer import DEFAULT_LEARNER, PAPER_LEARNER

    return DEFAULT_LEARNER, PAPER_LEARNER


class _PresetParser(argparse.ArgumentParser):
    """An argument parser that expands ``--preset NAME`` (:mod:`ogmp.cli.presets`) before parsing, and
    refuses a ``--task`` beside it that is not the preset's."""

    def parse_known_args(self, args=None, namespace=None):  # type: ignore[override]
        import sys

        try:
            args, preset = expand_preset(list(sys.argv[1:] if args is None else args))
        except ValueError as err:
            self.error(str(err))
        known, extra = super().parse_known_args(args, namespace)
        if getattr(known, "preset", None) is not None:  # argparse took an abbreviation that expand_preset did not
            self.error("--preset: write the flag in full (--preset NAME); an abbreviation of it is not expanded")
        if preset is not None and known.task != preset.task:
            self.error(f"--task: the preset is a {preset.task} recipe, got --task {known.task}")
        return known, extra


def build_parser(
    prog: str = "ogmp-train", description: str = "Oracle-guided PPO on a task environment."
) -> argparse.ArgumentParser:
    """The parser of every :class:`~ogmp.train.TrainConfig` flag (``ogmp-train``'s; ``ogmp-distill`` adds its own)."""
    parser = _PresetParser(prog=prog, description=description)
    parser.add_argument(
        "--preset", choices=sorted(PRESETS), default=None,
        help="a named, measured set of these flags (ogmp.cli.presets), expanded first: flags given beside it "
        "override its own; " + "; ".join(f"{name}: {p.description}" for name, p in sorted(PRESETS.items())),
    )  # fmt: skip
    parser.add_argument("--task", choices=task_names(), default="dive")
    parser.add_argument("--oracle", default="prev", help="li, lqr, prev, mpc or module:Class")
    parser.add_argument(
        "--rho",
        type=_rho,
        default=None,
        help="exploration bound [m] (task default), or 'auto': predicted from the oracle's ε̂ by --alpha-fit",
    )
    parser.add_argument(
        "--min-reward", type=float, default=None,
        help="Eq. 12: a training step's reward under this ends the episode (task default 0.5, the paper's)",
    )  # fmt: skip
    parser.add_argument(
        "--end-on-platform", action="store_true",
        help="dive: a training episode ends when its flip is over and the robot never left the platform",
    )  # fmt: skip
    parser.add_argument(
        "--rsi-states", default=None, metavar="FILE",
        help="RSI episodes start at recorded robot states (.npz of examples/record_policy_states.py: a dive's "
        "around its landings, parkour's on their tracks)",
    )  # fmt: skip
    parser.add_argument(
        "--alpha-fit",
        type=pathlib.Path,
        default=None,
        help="α fit for --rho auto (default runs/rho_sweep_<task>/alpha_fit.json, written by ogmp-rho-sweep)",
    )
    parser.add_argument(
        "--epsilon-dir",
        type=pathlib.Path,
        default=None,
        help="--rho auto: where ogmp-epsilon wrote the oracle's ε̂ (default: the fit's folder; estimated if absent)",
    )
    parser.add_argument("--horizon", type=positive_int, default=30, help="oracle horizon Δt [control steps]")
    parser.add_argument(
        "--obs",
        type=_observations,
        default=None,
        help=f"comma-separated observation parts beyond proprioception, of {OBSERVATION_PARTS}",
    )
    defaults = _train_defaults()
    _, PAPER_LEARNER = _learners()
    parser.add_argument("--num-envs", type=positive_int, default=defaults.num_envs, help="worlds stepped together")
    parser.add_argument(
        "--steps-per-env",
        type=positive_int,
        default=defaults.steps_per_env,
        help="rollout steps per world and iteration",
    )
    paper = type(defaults).paper()
    learner = f"(default {defaults.mini_batches}; --paper: {paper.mini_batches} of its {paper.num_envs} worlds)"
    parser.add_argument(
        "--mini-batches",
        type=positive_int,
        default=None,
        help=f"PPO mini-batches per epoch (must divide --num-envs: each holds whole worlds) {learner}",
    )
    parser.add_argument(
        "--epochs", type=positive_int, default=None,
        help=f"PPO epochs per iteration (default {defaults.epochs}; --paper: {PAPER_LEARNER['epochs']})",
    )  # fmt: skip
    parser.add_argument(
        "--learning-rate",
        type=positive_float,
        default=None,
        help=f"PPO's learning rate, the first with --lr-schedule adaptive (default {defaults.learning_rate:g}; "
        f"--paper: {PAPER_LEARNER['learning_rate']:g})",
    )
    parser.add_argument(
        "--lr-schedule",
        choices=["fixed", "adaptive"],
        default=None,
        help="PPO's learning-rate schedule: fixed (--paper's), or rsl_rl's KL-adaptive (as legged_gym; "
        "--desired-kl; the default)",
    )
    parser.add_argument(
        "--desired-kl", type=positive_float, default=defaults.desired_kl,
        help="the KL per update that --lr-schedule adaptive keeps the learning rate at",
    )  # fmt: skip
    parser.add_argument(
        "--gamma", type=unit_fraction, default=defaults.gamma, help="PPO discount per control step (0.95: the paper)"
    )
    parser.add_argument("--lam", type=unit_fraction, default=defaults.lam, help="GAE's λ")
    parser.add_argument("--iterations", type=positive_int, default=100)
    parser.add_argument("--save-interval", type=positive_int, default=10)
    parser.add_argument(
        "--weight-average", type=non_negative_float, default=0.0, metavar="DECAY",
        help="Polyak average of the actor's weights, decay per PPO update (e.g. 0.99): every model_<it>.pt "
        "gets a twin ema_<it>.pt with the averaged actor (0: none, the paper's)",
    )  # fmt: skip
    parser.add_argument(
        "--eval-episodes",
        type=non_negative_int,
        default=10,
        help="test-environment episodes at every checkpoint (0: none)",
    )
    parser.add_argument(
        "--entropy-coef",
        type=non_negative_float,
        default=0.0,
        help="PPO entropy bonus (0: none; the learned std may collapse)",
    )
    parser.add_argument(
        "--min-std",
        type=non_negative_float,
        default=1e-6,
        help="floor of the learned action std (the paper fixed it at 0.13)",
    )
    parser.add_argument(
        "--init-std", type=positive_float, default=defaults.init_std,
        help="initial action std [rad of joint target] (the paper's fixed 0.13 was at kp 30: 3.9 N·m of torque noise)",
    )  # fmt: skip
    parser.add_argument(
        "--device", default="cpu", help="torch device of the policy and the PPO update, e.g. cuda (worlds: CPU)"
    )
    parser.add_argument(
        "--time-budget", type=positive_float, default=None, metavar="SECONDS",
        help="stop after the first iteration past this much wall clock of the run (summed over resumes)",
    )  # fmt: skip
    parser.add_argument(
        "--torch-threads", type=non_negative_int, nargs=2, default=list(defaults.torch_threads),
        metavar=("COLLECT", "UPDATE"),
        help="torch CPU threads while collecting rollouts and in the PPO update (0: every CPU)",
    )  # fmt: skip
    parser.add_argument(
        "--policy", choices=("lstm", "mlp"), default=None,
        help="the learner: a feed-forward MLP with observation normalisation (the default), or the paper's "
        "recurrent LSTM (--paper's)",
    )  # fmt: skip
    parser.add_argument(
        "--mlp-hidden", type=positive_int, nargs="+", default=list(defaults.mlp_hidden), help="MLP layer sizes"
    )
    parser.add_argument(
        "--history", type=non_negative_int, default=None,
        help="past control steps of proprioception and joint targets in the observation (0: none; default "
        f"{defaults.history}; --paper: {PAPER_LEARNER['history']})",
    )  # fmt: skip
    parser.add_argument(
        "--rsi", type=non_negative_float, default=defaults.rsi_fraction,
        help="fraction of training episodes started at a random sample of the oracle's reference (0: none)",
    )  # fmt: skip
    parser.add_argument(
        "--rsi-steps", type=positive_int, default=None,
        help="RSI draws its start over this many control steps of the reference chain (default: the first reference)",
    )  # fmt: skip
    parser.add_argument(
        "--rsi-window", type=float, nargs=2, default=list(defaults.rsi_window), metavar=("LOW", "HIGH"),
        help="RSI draws its start over this part of its span (fractions; 0.7 1.0: a dive's landing)",
    )  # fmt: skip
    parser.add_argument(
        "--rsi-reuse", type=non_negative_int, default=defaults.rsi_reuse, metavar="R",
        help="an RSI episode may restart on its world's last drawn variant and reference up to R times (no query)",
    )  # fmt: skip
    parser.add_argument(
        "--rsi-momentum-scale", type=non_negative_float, nargs=2, default=list(defaults.rsi_momentum_scale),
        metavar=("LOW", "HIGH"),
        help="an RSI start's spin and horizontal velocity scaled by a factor from [LOW, HIGH] (0 0: straight drops)",
    )  # fmt: skip
    parser.add_argument(
        "--transition-grace", type=non_negative_int, nargs=2, default=list(defaults.transition_grace),
        metavar=("BEFORE", "AFTER"),
        help="control steps before and after a planned take-off or touchdown in which only a fall ends an episode",
    )  # fmt: skip
    parser.add_argument(
        "--symmetry", choices=("none", "augment", "loss", "both"), default=defaults.symmetry,
        help="use the left-right mirror: mirrored samples in the PPO update, a mirror loss, or both (--policy mlp)",
    )  # fmt: skip
    parser.add_argument(
        "--action-offset", choices=ACTION_OFFSETS, default=defaults.action_offset,
        help="actions are the joint targets (none, the paper's) or offsets from the reference's leg pose",
    )  # fmt: skip
    parser.add_argument(
        "--action-lead", type=non_negative_int, default=defaults.action_lead,
        help="--action-offset reference: take the leg pose this many samples ahead (the PD joints lag)",
    )  # fmt: skip
    parser.add_argument(
        "--landing-pose", choices=LANDING_POSES, default=defaults.landing_pose,
        help="--action-offset reference: the legs' pose at a touchdown (the stance crouch, or straight legs held)",
    )  # fmt: skip
    parser.add_argument(
        "--landing-hold", type=non_negative_int, default=defaults.landing_hold,
        help="--landing-pose straight: samples the straight legs are held after the touchdown",
    )  # fmt: skip
    parser.add_argument(
        "--flight-pose", choices=FLIGHT_POSES, default=defaults.flight_pose,
        help="--action-offset reference: the legs' pose in flight (nominal, or tucked: a faster turn)",
    )  # fmt: skip
    parser.add_argument(
        "--action-prior", default=defaults.action_prior, metavar="FILE",
        help="an open-loop prior (.npz, examples/open_loop_prior.py: the dive's flips, parkour's jumps) added to "
        "the action; the run keeps a copy",
    )  # fmt: skip
    parser.add_argument(
        "--prior-exclusive", action="store_true",
        help="with --action-prior: the prior drives alone over its steps (from the true start, or from each "
        "jump's start), the policy after",
    )  # fmt: skip
    parser.add_argument(
        "--angular-velocity-weight", type=non_negative_float, default=defaults.angular_velocity_weight,
        help="add w·exp(-0.1·‖ω − ω_ref‖) to the reward (the base's angular velocity; 0: the paper's reward)",
    )  # fmt: skip
    parser.add_argument(
        "--upright-bonus", type=non_negative_float, default=defaults.upright_bonus,
        help="add this to the reward at every step the trunk is upright (within the landed tilt; 0: the paper's)",
    )  # fmt: skip
    parser.add_argument(
        "--reward", nargs="+", default=[], metavar="FIELD=VALUE", type=reward_item,
        help="change Eq. 11's named weights and scales, e.g. position_weight=0 orientation_weight=0 "
        "(with --upright-bonus: a survival reward); the paper's by default",
    )  # fmt: skip
    parser.add_argument(
        "--timing", nargs="+", default=[], metavar="FIELD=VALUE", type=timing_item,
        help="change the oracle plan's ModeTiming fields, e.g. flip_landing_feet=momentum flip_spin_stop=0.05",
    )  # fmt: skip
    parser.add_argument(
        "--zero-init-actor", action="store_true",
        help="zero the actor's last layer: the untrained mean action is 0 (with --action-offset reference: the prior)",
    )  # fmt: skip
    parser.add_argument(
        "--init-from", default=None, metavar="CHECKPOINT",
        help="start from another run's checkpoint (actor, critic, normalisers, std; not its optimiser or count)",
    )  # fmt: skip
    parser.add_argument(
        "--platform-heights", type=positive_float, nargs=2, default=None, metavar=("LOW", "HIGH"),
        help="dive: the training env's platform heights [m] (the test env keeps the paper's 1.0-1.75)",
    )  # fmt: skip
    parser.add_argument(
        "--flip-direction-weights", type=non_negative_float, nargs=4, default=None,
        metavar=("FRONT", "BACK", "LEFT", "RIGHT"),
        help="dive: relative weights of the flip directions the training episodes draw (default uniform; "
        "the test env keeps them uniform)",
    )  # fmt: skip
    parser.add_argument(
        "--platform-height-step", type=non_negative_float, default=None, metavar="M",
        help="dive: draw the training platforms' heights on a grid of this step [m] (default: uniform); the "
        "env then keeps each height's first reference instead of querying the oracle at every reset (the "
        "test env keeps uniform heights)",
    )  # fmt: skip
    parser.add_argument(
        "--platform-height-weights", type=non_negative_float, nargs="+", default=None, metavar="W",
        help="dive: relative weights of equal bins of the training platforms' heights, low to high (e.g. 1 1 2: "
        "the top third drawn twice as often; default uniform; the test env keeps uniform heights)",
    )  # fmt: skip
    parser.add_argument(
        "--direction-code", choices=DIRECTION_CODES, default=None,
        help="dive: how the mode command codes a flip's direction: index (one number over [-1, 1], the "
        "default) or vector (its heading-frame (dx, dy) in two more columns)",
    )  # fmt: skip
    parser.add_argument(
        "--pace-speeds", type=non_negative_float, nargs=2, default=None, metavar=("LOW", "HIGH"),
        help="parkour curriculum: each training episode commands a pace speed [m/s] drawn from [LOW, HIGH] "
        "(the test env keeps the paper's 1 m/s)",
    )  # fmt: skip
    parser.add_argument(
        "--lag-limit", type=positive_float, default=None, metavar="M",
        help="parkour: a training episode also ends when the base is more than M metres behind its reference "
        "along the track, within --transition-grace too (default: Eq. 12 alone)",
    )  # fmt: skip
    parser.add_argument(
        "--track", nargs="+", default=[], metavar="FIELD=VALUE", type=track_item,
        help="parkour curriculum: the training env's tracks drawn with these Track.random options, e.g. "
        "kinds=flat or kinds=flat,block block_height=0.1,0.2 (the test env keeps the paper's tracks)",
    )  # fmt: skip
    parser.add_argument(
        "--encoder", default=None, metavar="FILE",
        help="the mode command is this trained mode encoder's latent (an ogmp-encoder encoder.pt; the paper's "
        "parkour observes it), instead of the one-hot mode and its parameters; the run keeps a copy",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--paper", action="store_true",
        help="the paper's learner (LSTM, 8 epochs, learning rate 1e-4 fixed) and scale (≈51k samples per iteration); "
        "learner flags given beside it still apply",
    )  # fmt: skip
    parser.add_argument("--run-dir", type=pathlib.Path, default=None, help="default runs/<task>_<oracle>")
    parser.add_argument("--resume", action="store_true", help="continue the run in --run-dir from last.pt")
    return parser


def config_from_args(args: argparse.Namespace, parser: argparse.ArgumentParser):
    """The :class:`~ogmp.train.TrainConfig` and run directory of parsed ``build_parser`` flags (a bad value
    is the parser's error)."""
    from ogmp.train import TrainConfig

    DEFAULT_LEARNER, PAPER_LEARNER = _learners()
    if args.rho == "auto":
        from ogmp.analysis.rho import resolve_auto_rho

        fit = args.alpha_fit or pathlib.Path("runs") / f"rho_sweep_{args.task}" / "alpha_fit.json"
        try:
            args.rho = resolve_auto_rho(args.task, args.oracle, fit, args.epsilon_dir)
        except ValueError as err:
            parser.error(str(err))
    # the learner flags not given come from the default learner, or with --paper from the paper's
    preset = PAPER_LEARNER if args.paper else DEFAULT_LEARNER
    learner = {name: preset[name] if getattr(args, name) is None else getattr(args, name)
               for name in ("policy", "history", "epochs", "mini_batches", "learning_rate", "lr_schedule")}  # fmt: skip
    fields = dict(
        task=args.task,
        oracle=args.oracle,
        rho=args.rho,
        min_reward=args.min_reward,
        end_on_platform=args.end_on_platform,
        rsi_states=args.rsi_states,
        horizon=args.horizon,
        observations=args.obs,
        iterations=args.iterations,
        save_interval=args.save_interval,
        weight_average=args.weight_average,
        eval_episodes=args.eval_episodes,
        entropy_coef=args.entropy_coef,
        learning_rate=learner["learning_rate"],
        lr_schedule=learner["lr_schedule"],
        desired_kl=args.desired_kl,
        gamma=args.gamma,
        lam=args.lam,
        min_std=args.min_std,
        init_std=args.init_std,
        device=args.device,
        torch_threads=tuple(args.torch_threads),
        time_budget=args.time_budget,
        seed=args.seed,
        policy=learner["policy"],
        epochs=learner["epochs"],
        mlp_hidden=tuple(args.mlp_hidden),
        history=learner["history"],
        rsi_fraction=args.rsi,
        rsi_steps=args.rsi_steps,
        rsi_window=tuple(args.rsi_window),
        rsi_reuse=args.rsi_reuse,
        rsi_momentum_scale=tuple(args.rsi_momentum_scale),
        symmetry=args.symmetry,
        transition_grace=tuple(args.transition_grace),
        action_offset=args.action_offset,
        action_lead=args.action_lead,
        landing_pose=args.landing_pose,
        landing_hold=args.landing_hold,
        flight_pose=args.flight_pose,
        action_prior=args.action_prior,
        prior_exclusive=args.prior_exclusive,
        angular_velocity_weight=args.angular_velocity_weight,
        upright_bonus=args.upright_bonus,
        timing=dict(args.timing),
        zero_init_actor=args.zero_init_actor,
        init_from=args.init_from,
        platform_heights=None if args.platform_heights is None else tuple(args.platform_heights),
        flip_direction_weights=None if args.flip_direction_weights is None else tuple(args.flip_direction_weights),
        env_overrides={
            **dict(args.reward),
            **({} if args.pace_speeds is None else {"pace_speeds": tuple(args.pace_speeds)}),
            **({} if args.lag_limit is None else {"lag_limit": args.lag_limit}),
            **({} if args.platform_height_step is None else {"platform_height_step": args.platform_height_step}),
            **(
                {}
                if args.platform_height_weights is None
                else {"platform_height_weights": tuple(args.platform_height_weights)}
            ),
            **({} if args.direction_code is None else {"direction_code": args.direction_code}),
            **({"training_track_options": dict(args.track)} if args.track else {}),
            **({} if args.encoder is None else {"encoder": args.encoder}),
        },
    )
    if not args.paper:
        fields.update(num_envs=args.num_envs, steps_per_env=args.steps_per_env, mini_batches=learner["mini_batches"])
    elif args.mini_batches is not None:
        fields.update(mini_batches=args.mini_batches)
    try:
        cfg = TrainConfig.paper(**fields) if args.paper else TrainConfig(**fields)
    except ValueError as err:
        parser.error(str(err))
    run_dir = args.run_dir or pathlib.Path("runs") / f"{args.task}_{safe_name(args.oracle)}"
    return cfg, run_dir


def main(argv: list[str] | None = None) -> None:
    """``ogmp-train --task {parkour,dive} --oracle {li,lqr,prev,mpc} --rho R --horizon H --obs ...``"""
    import shlex
    import sys

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    cfg, run_dir = config_from_args(args, parser)

    from ogmp.train.trainer import RunSetupError

    # for the run's model card: a preset written out, so that the command stays what trained the run
    command = "ogmp-train " + shlex.join(expand_preset(argv)[0])
    try:
        from ogmp.train import train

        last = train(cfg, run_dir, resume=args.resume, command=command)
    except RunSetupError as err:  # an unreadable run directory or checkpoint, named; nothing was written
        parser.error(str(err))
    print(f"wrote {last}")
