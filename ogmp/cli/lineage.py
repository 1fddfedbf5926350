"""``ogmp-lineage``: training in stages, each continuing from the best checkpoint of the stage before.

::

    ogmp-lineage --preset dive-flight --budgets 1200 2400 3300 --run-dir runs/dive_lineage -- \\
        --gamma 0.99 --flip-direction-weights 2 1 1 1 --platform-height-step 0.01 --direction-code vector

The flags after ``--`` are ``ogmp-train``'s and go to every stage; ``--stage-flags "K=FLAGS"`` adds
``ogmp-train`` flags to stage K alone, after the common ones (so that they override them: e.g. a last stage
that fine-tunes with ``--stage-flags "3=--desired-kl 0.005 --num-envs 128"``). Stage 1 is ``ogmp-train --preset P
FLAGS --seed S --time-budget B1 --run-dir RUN/stage1``; stage k > 1 is the preset's flags written out
(less ``--zero-init-actor``: the actor comes from the checkpoint) and FLAGS, with ``--init-from`` the
checkpoint chosen in stage k - 1 and ``--time-budget Bk``. The chosen checkpoint of a stage is the best of
its last ``--choose-last`` checkpoints (the Polyak twins ``ema_<it>.pt`` where the run keeps them, else
``model_<it>.pt``) by ``--metric`` summed over ``--choose-seeds``' test episodes (``ogmp-eval --seed``;
a tie goes to the newer checkpoint). The last stage is scored the same way: its best is the lineage's.

``RUN/lineage.json`` records the settings, every stage's command, every score and every choice, written
atomically after each step; run the same command again to resume: finished stages and scores are kept, an
interrupted stage continues from its ``last.pt`` (``ogmp-train --resume``: the stage's budget counts its
wall clock over the resumes). ``--dry-run`` prints the stage commands and trains nothing.

``--own-states K ...`` (dive): before stage K trains, the checkpoint chosen in stage K - 1 flies
``--own-states-episodes`` test flips from the true start (directions in turn, heights uniform, drawn with
seed ``--own-states-seed`` + K) and every state at control steps ``--own-states-steps LOW HIGH`` before a
fall is recorded (``ogmp.train.open_loop.record_states``) to ``RUN/stage<K>_states.npz``; stage K's RSI
starts are those states (``--rsi-states``): the landings that the policy's own flights lead to, which the
reference's samples only approximate. The recording (path, checkpoint, count, seconds) goes to the record.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import pathlib
import shlex
import sys
from typing import Any

from ogmp.cli.argtypes import positive_float, positive_int
from ogmp.cli.presets import PRESETS
from ogmp.io import write_json

__all__ = ["main", "stage_argv"]

#: ogmp-train flags that the lineage sets itself, per stage
OWNED_FLAGS = ("--run-dir", "--init-from", "--time-budget", "--resume", "--seed", "--preset")
CHOSEN = "<the checkpoint chosen in stage {k}>"


def _without(flags: list[str], flag: str, values: int) -> list[str]:
    """``flags`` with every ``flag`` and the ``values`` arguments after it taken out."""
    out, i = [], 0
    while i < len(flags):
        if flags[i] == flag:
            i += 1 + values
            continue
        out.append(flags[i])
        i += 1
    return out


def stage_argv(
    stage: int, preset: str | None, flags: list[str], seed: int, budget: float, run_dir: pathlib.Path,
    init_from: str | None, extra: list[str] | None = None,
) -> list[str]:  # fmt: skip
    """The ``ogmp-train`` arguments of stage ``stage`` (1-based) of a lineage; ``extra``: that stage's own
    flags, after the common ``flags``."""
    tail = ["--seed", str(seed), "--time-budget", f"{budget:g}", "--run-dir", str(run_dir)]
    flags = [*flags, *(extra or [])]
    if stage == 1:
        return [*(["--preset", preset] if preset else []), *flags, *tail]
    base = [*(PRESETS[preset].expanded() if preset else []), *flags]
    base = _without(_without(base, "--zero-init-actor", 0), "--time-budget", 1)
    return [*base, "--init-from", str(init_from), *tail]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ogmp-lineage",
        description="Train in stages, each from the best of the last stage's checkpoints at test seeds.",
        epilog="Flags after -- are ogmp-train's, given to every stage (e.g. -- --gamma 0.99).",
    )
    parser.add_argument("--preset", choices=sorted(PRESETS), default=None, help="ogmp-train's --preset for every stage")
    parser.add_argument(
        "--budgets", type=positive_float, nargs="+", required=True, metavar="SECONDS",
        help="each stage's wall clock of training [s]; one stage per budget",
    )  # fmt: skip
    parser.add_argument("--run-dir", type=pathlib.Path, required=True, help="the lineage's folder: RUN/stage<k>")
    parser.add_argument("--seed", type=int, default=0, help="every stage's training seed")
    parser.add_argument(
        "--choose-seeds", type=int, nargs="+", default=[1, 11], metavar="SEED",
        help="test seeds the choice is made at (keep others for a held-out measurement)",
    )  # fmt: skip
    parser.add_argument("--choose-last", type=positive_int, default=5, help="how many of a stage's newest checkpoints")
    parser.add_argument("--episodes", type=positive_int, default=100, help="test episodes per checkpoint and seed")
    parser.add_argument("--num-envs", type=positive_int, default=10, help="worlds of the evaluations")
    parser.add_argument(
        "--metric", default=None,
        help="the evaluation summary's key to choose by (default: dive flips_landed, parkour displacement_mean)",
    )  # fmt: skip
    parser.add_argument(
        "--stage-flags", action="append", default=[], metavar="K=FLAGS",
        help="ogmp-train flags for stage K alone, after the common ones, as one quoted string (repeatable)",
    )  # fmt: skip
    parser.add_argument(
        "--own-states", type=positive_int, nargs="+", default=[], metavar="K",
        help="dive: stages whose RSI starts are the states of the previous stage's chosen policy's own test "
        "flights, recorded before the stage trains (--rsi-states)",
    )  # fmt: skip
    parser.add_argument(
        "--own-states-steps", type=int, nargs=2, default=[12, 45], metavar=("LOW", "HIGH"),
        help="--own-states: the control steps LOW <= t < HIGH of each flight recorded (default 12 45: the flight "
        "after the take-off, the touchdown and the catch)",
    )  # fmt: skip
    parser.add_argument("--own-states-episodes", type=positive_int, default=256, help="--own-states: flights flown")
    parser.add_argument(
        "--own-states-seed", type=int, default=100, help="--own-states: stage K's flights are drawn with this + K"
    )
    parser.add_argument("--dry-run", action="store_true", help="print the stage commands; train nothing")
    return parser


def _check_owned(parser: argparse.ArgumentParser, flags: list[str], where: str) -> None:
    for flag in flags:
        if flag.split("=", 1)[0] in OWNED_FLAGS:
            parser.error(f"{flag.split('=', 1)[0]}: set by the lineage, not among the ogmp-train flags {where}")


def _stage_flags(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[int, list[str]]:
    """``--stage-flags K=FLAGS`` as {K: [flag, ...]}, refused by name for a stage the budgets do not have, a
    second entry for one stage, a string that does not split or a flag the lineage sets."""
    out: dict[int, list[str]] = {}
    for entry in args.stage_flags:
        stage, _, text = entry.partition("=")
        if not stage.isdigit() or not 1 <= int(stage) <= len(args.budgets):
            parser.error(
                f"--stage-flags: expected a stage number in 1..{len(args.budgets)} (one per budget), got {stage!r}"
            )
        if int(stage) in out:
            parser.error(f"--stage-flags: stage {stage} given twice; put its flags in one string")
        try:
            split = shlex.split(text)
        except ValueError as err:
            parser.error(f"--stage-flags: stage {stage}'s flags {text!r} do not split ({err})")
        _check_owned(parser, split, f"of --stage-flags {stage}")
        out[int(stage)] = split
    return out


def _own_states(parser: argparse.ArgumentParser, args: argparse.Namespace) -> list[int]:
    """``--own-states`` as sorted stage numbers, refused by name for stage 1 (no policy before it), a stage
    the budgets do not have, or a stage given twice; ``--own-states-steps`` refused unless 0 <= LOW < HIGH."""
    stages = list(args.own_states)
    for k in stages:
        if not 2 <= k <= len(args.budgets):
            parser.error(
                f"--own-states: expected stages in 2..{len(args.budgets)} (stage 1 has no policy before it to fly "
                f"the flights), got {k}"
            )
    if len(set(stages)) != len(stages):
        parser.error(f"--own-states: a stage given twice in {stages}")
    low, high = args.own_states_steps
    if not 0 <= low < high:
        parser.error(f"--own-states-steps: expected control steps 0 <= LOW < HIGH, got {low} {high}")
    return sorted(stages)


def _own_settings(args: argparse.Namespace, own: list[int]) -> dict:
    return {"stages": own, "steps": list(args.own_states_steps), "episodes": args.own_states_episodes,
            "seed": args.own_states_seed}  # fmt: skip


#: the settings that apply stage by stage: a resume may change them for the stages not started yet
_STAGEWISE = ("stage_flags", "own_states")


def _stage_setting(key: str, value: Any, k: int) -> Any:
    """What the lineage setting ``key`` (its recorded ``value``; ``None`` in a record from before the field)
    asks of stage ``k``: its own flags, or the own-states recording it starts from (``None`` if none)."""
    if key == "stage_flags":
        return (value or {}).get(str(k))
    if not value or k not in value["stages"]:  # own_states
        return None
    return {name: v for name, v in value.items() if name != "stages"}


def _settings(
    args: argparse.Namespace, flags: list[str], metric: str, stage_flags: dict[int, list[str]], own: list[int]
) -> dict:
    return {
        "preset": args.preset, "flags": flags, "seed": args.seed, "budgets": list(args.budgets),
        "choose_seeds": list(args.choose_seeds), "choose_last": args.choose_last, "episodes": args.episodes,
        "metric": metric, "stage_flags": {str(k): v for k, v in sorted(stage_flags.items())},
        "own_states": _own_settings(args, own),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    """``ogmp-lineage --budgets B1 B2 ... --run-dir RUN [--preset P] [-- ogmp-train flags]``"""
    argv = list(sys.argv[1:] if argv is None else argv)
    own, flags = (argv[: argv.index("--")], argv[argv.index("--") + 1 :]) if "--" in argv else (argv, [])
    parser = _parser()
    args = parser.parse_args(own)
    _check_owned(parser, flags, "after --")
    stage_flags = _stage_flags(parser, args)
    own = _own_states(parser, args)

    from ogmp.cli.train import build_parser, config_from_args

    train_parser = build_parser()
    for k in [1, *sorted({k for k in [*stage_flags, *own] if k > 1})]:
        # every flag checked by ogmp-train's own parser and configuration before anything trains; a later
        # stage's own flags as if they were stage 1's (its --init-from is not chosen yet)
        argv_k = stage_argv(1, args.preset, flags, args.seed, args.budgets[k - 1], args.run_dir / f"stage{k}",
                            None, stage_flags.get(k))  # fmt: skip
        try:
            cfg_k = config_from_args(train_parser.parse_args(argv_k), train_parser)[0]
        except SystemExit:
            where = "after --" if k == 1 else f"of --stage-flags {k}"
            parser.error(f"the ogmp-train flags {where} are refused (ogmp-train's message above)")
        if k == 1:
            task = cfg_k.task
        if k in own and (task != "dive" or cfg_k.rsi_fraction <= 0 or cfg_k.rsi_states is not None):
            why = (f"recorded flights are a dive's; task is {task!r}" if task != "dive"
                   else "its RSI fraction is 0 (give --rsi)" if cfg_k.rsi_fraction <= 0
                   else "its flags give --rsi-states already")  # fmt: skip
            parser.error(f"--own-states: stage {k} cannot start from its policy's own states: {why}")
    from ogmp.train.choose import DEFAULT_METRIC

    metric = args.metric or DEFAULT_METRIC.get(task, "return_mean")
    if args.dry_run:
        for k, budget in enumerate(args.budgets, start=1):
            command = stage_argv(k, args.preset, flags, args.seed, budget, args.run_dir / f"stage{k}",
                                 CHOSEN.format(k=k - 1), _extra(args, k, stage_flags, own))  # fmt: skip
            print("ogmp-train " + shlex.join(command))
        return
    from ogmp.train import RunSetupError

    try:
        _run(args, flags, metric, stage_flags, own)
    except (RunSetupError, ValueError) as err:  # a missing checkpoint, a metric the summary lacks: named
        parser.error(str(err))


def _states_path(args: argparse.Namespace, k: int) -> pathlib.Path:
    return args.run_dir / f"stage{k}_states.npz"


def _extra(args: argparse.Namespace, k: int, stage_flags: dict[int, list[str]], own: list[int]) -> list[str]:
    """Stage ``k``'s own ogmp-train flags: its ``--stage-flags``, then its recorded states' ``--rsi-states``."""
    return [*stage_flags.get(k, []), *(["--rsi-states", str(_states_path(args, k))] if k in own else [])]


def _record_own_states(args: argparse.Namespace, k: int, chosen: str) -> dict:
    """Fly the ``chosen`` checkpoint's test flips and write their states for stage ``k``: what was recorded."""
    import time

    from ogmp.train.open_loop import record_policy_states, save_states

    started = time.monotonic()
    path = pathlib.Path(chosen)
    seed = args.own_states_seed + k
    states = record_policy_states(path.parent, path.name, args.own_states_episodes, tuple(args.own_states_steps),
                                  seed=seed)  # fmt: skip
    save_states(_states_path(args, k), states)
    return {"path": str(_states_path(args, k)), "checkpoint": chosen, "seed": seed, "states": len(states["step"]),
            "seconds": round(time.monotonic() - started, 1)}  # fmt: skip


def _run(
    args: argparse.Namespace, flags: list[str], metric: str, stage_flags: dict[int, list[str]], own: list[int]
) -> None:
    from ogmp.cli.train import main as train_main
    from ogmp.train.choose import best_checkpoint, recent_checkpoints, score_checkpoint

    record_path = args.run_dir / "lineage.json"
    settings = _settings(args, flags, metric, stage_flags, own)
    if record_path.is_file():
        try:
            record = json.loads(record_path.read_text())
        except ValueError as err:
            raise ValueError(f"--run-dir: {str(record_path)!r} is not a lineage record ({err})") from None
        if not (isinstance(record, dict) and {"settings", "stages"} <= record.keys()):
            raise ValueError(f"--run-dir: {str(record_path)!r} is not a lineage record (no settings and stages)")
        for key, value in settings.items():
            recorded = record["settings"].get(key)
            if key == "budgets" and recorded == value[: len(recorded)]:
                continue  # the same stages, perhaps with more after them
            if key in _STAGEWISE:  # the started stages alike; a stage not started yet may change
                started = range(1, len(record["stages"]) + 1)
                recorded, value = (
                    {str(k): v for k in started if (v := _stage_setting(key, setting, k)) is not None}
                    for setting in (recorded, value)
                )  # what each started stage was asked
            if recorded != value:
                raise ValueError(
                    f"--run-dir: {str(args.run_dir)!r} holds a lineage with {key} {recorded!r}, not {value!r}; "
                    "give a new --run-dir"
                )
        record["settings"] = settings
    else:
        if any((args.run_dir / f"stage{k}").exists() for k in range(1, len(args.budgets) + 1)):
            raise ValueError(
                f"--run-dir: {str(args.run_dir)!r} has stage folders but no lineage.json; give a new --run-dir"
            )
        record = {"settings": settings, "stages": []}
    chosen: str | None = None
    for k, budget in enumerate(args.budgets, start=1):
        stage_dir = args.run_dir / f"stage{k}"
        if len(record["stages"]) < k:
            record["stages"].append({"run_dir": str(stage_dir), "trained": False, "scores": {}, "chosen": None})
        stage = record["stages"][k - 1]
        command = stage_argv(k, args.preset, flags, args.seed, budget, stage_dir, chosen,
                             _extra(args, k, stage_flags, own))  # fmt: skip
        stage["command"] = "ogmp-train " + shlex.join(command)
        write_json(record_path, record)
        if not stage["trained"]:
            resume = (stage_dir / "last.pt").is_file()  # an interrupted stage goes on where it stopped
            if k in own and not resume:  # its start's own flights, recorded now (again, if interrupted before)
                assert chosen is not None  # stage k >= 2
                print(f"== stage {k}: recording the own flights of {chosen}", flush=True)
                stage["own_states"] = _record_own_states(args, k, chosen)
                write_json(record_path, record)
            print(f"== stage {k}: {'resuming' if resume else 'training'} {stage_dir} ({budget:g} s)", flush=True)
            if resume:
                train_main(["--run-dir", str(stage_dir), "--resume", "--time-budget", f"{budget:g}"])
            else:
                train_main(command)
            stage["trained"] = True
            write_json(record_path, record)
        recent = recent_checkpoints(stage_dir, args.choose_last)
        for name in recent:
            if name not in stage["scores"]:
                scores = score_checkpoint(stage_dir, name, args.choose_seeds, metric, args.episodes, args.num_envs)
                stage["scores"][name] = {str(seed): value for seed, value in scores.items()}
                write_json(record_path, record)
                print(f"   stage {k} {name}: {metric} " + " ".join(f"{v:.3f}" for v in scores.values()), flush=True)
        stage["chosen"] = best_checkpoint({name: stage["scores"][name] for name in recent})
        write_json(record_path, record)
        chosen = str(stage_dir / stage["chosen"])
        print(f"== stage {k}: chose {stage['chosen']}", flush=True)
    print(f"the lineage's best checkpoint: {chosen} (record: {record_path})")


if __name__ == "__main__":
    main()
