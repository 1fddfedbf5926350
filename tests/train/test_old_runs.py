"""Run directories written before the layout change still load, evaluate (to the same numbers) and resume.

``tests/data/run_dive_before_layout`` was written by ``ogmp.train.train`` at commit c30b70b (a 2-iteration
dive run with a small LSTM); ``eval_baseline.json`` is what ``evaluate(run, episodes=4, num_envs=2)``
gave there, re-recorded when the references changed on purpose (the flip clearance schedule, the
linear backends' law over the contact schedule, the plans' push-offs, ballistic hops and landings, the
flip landing's shorter stroke, its spin stopped over the landing stance, then again within the
touchdown's step; re-plans told by the env that the feet touch the ground) and when evaluation began to
stratify its dive episodes by direction and to count every episode it starts, and when the joints got
their armature.
"""

from __future__ import annotations

import json
import pathlib
import shutil

import pytest
import torch

from ogmp.cli import train_main
from ogmp.train import evaluate
from ogmp.train.pipeline import InferencePipeline

OLD_RUN = pathlib.Path(__file__).resolve().parents[1] / "data" / "run_dive_before_layout"


def test_an_old_run_evaluates_to_the_numbers_it_gave():
    """The same episodes and lengths exactly; returns and displacements to 1e-6 relative (the old evaluation
    summed rewards after rsl_rl's float32 tensors, the rollout engine sums the environment's float64 rewards;
    and on another CPU MuJoCo's and Numba's floating point differ in the last digits: on the machine of
    2026-12-22 the displacement came out 2e-8 m off the one recorded on the machine before)."""
    baseline = json.loads((OLD_RUN / "eval_baseline.json").read_text())
    summary = evaluate(OLD_RUN, episodes=4, num_envs=2).summary()
    for key, value in baseline.items():
        if key.startswith(("episodes", "length", "flips")):
            assert summary[key] == value, key
        else:
            assert summary[key] == pytest.approx(value, rel=1e-6, abs=1e-12), key


def test_an_old_run_resumes_and_its_pipeline_runs(tmp_path):
    run = tmp_path / "run"
    shutil.copytree(OLD_RUN, run)
    train_main(["--run-dir", str(run), "--resume", "--iterations", "1"])
    assert torch.load(run / "last.pt", weights_only=False)["iter"] == 2  # continued after iteration 1
    pipe = InferencePipeline.from_run(run, num_envs=2)
    rollout = pipe.rollout(20, seed=0)
    assert rollout.rewards.shape[1] == 2


def test_the_evaluation_seed_chooses_the_test_episodes():
    """``evaluate(seed=...)``, as ``ogmp-eval --seed``: the same seed, the same episodes; another seed, other
    platform heights."""
    a = evaluate(OLD_RUN, episodes=4, num_envs=2, seed=5).summary()
    b = evaluate(OLD_RUN, episodes=4, num_envs=2, seed=5).summary()
    c = evaluate(OLD_RUN, episodes=4, num_envs=2, seed=6).summary()
    same = json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # (NaN-aware: a bin no episode ran)
    assert same and json.dumps(a, sort_keys=True) != json.dumps(c, sort_keys=True)
