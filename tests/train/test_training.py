"""ogmp-train / ogmp-eval smoke test: checkpoints, resume, atomic writes."""

from __future__ import annotations

import json

import pytest
import torch

from ogmp.cli import eval_main, train_main

TINY = ["--task", "dive", "--oracle", "prev", "--num-envs", "2", "--steps-per-env", "8", "--save-interval", "1"]


def test_train_resume_and_eval(tmp_path, capsys):
    run = tmp_path / "run"
    train_main([*TINY, "--iterations", "2", "--run-dir", str(run)])
    assert (run / "last.pt").is_file() and (run / "config.json").is_file()
    assert torch.load(run / "last.pt", weights_only=False)["iter"] == 1  # iterations 0 and 1
    assert list(run.glob("events.out.tfevents.*")), "TensorBoard log written"
    train_main([*TINY, "--iterations", "1", "--run-dir", str(run), "--resume"])
    assert torch.load(run / "last.pt", weights_only=False)["iter"] == 2  # continued, not restarted
    eval_main(["--run-dir", str(run), "--episodes", "2", "--num-envs", "2"])
    summary = json.loads((run / "eval_last.json").read_text())
    assert summary["episodes"] == 2 and summary["length_mean"] >= 1
    assert "return_mean" in capsys.readouterr().out


def test_a_trainer_killed_while_writing_leaves_the_last_checkpoint_intact(tmp_path, monkeypatch):
    run = tmp_path / "run"
    train_main([*TINY, "--iterations", "1", "--run-dir", str(run)])
    good = torch.load(run / "last.pt", weights_only=False)

    real_save = torch.save

    def dies_midway(obj, path, *args, **kwargs):
        with open(path, "wb") as f:  # half a file, then the process "dies"
            f.write(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", dies_midway)
    with pytest.raises(KeyboardInterrupt):
        train_main([*TINY, "--iterations", "1", "--run-dir", str(run), "--resume"])
    monkeypatch.setattr(torch, "save", real_save)
    survivor = torch.load(run / "last.pt", weights_only=False)
    assert survivor["iter"] == good["iter"]
    assert not (run / "model_1.pt").exists()  # the interrupted checkpoint never appeared under its name


def test_bad_arguments_are_named(tmp_path):
    from ogmp.train import TrainConfig, train

    with pytest.raises(SystemExit):
        train_main(["--obs", "lidar"])
    with pytest.raises(ValueError, match="resume: no checkpoint"):
        train(TrainConfig(iterations=1), tmp_path / "empty", resume=True)


def test_eval_curve_over_checkpoints(tmp_path):
    run = tmp_path / "run"
    train_main([*TINY, "--iterations", "2", "--run-dir", str(run)])
    eval_main(["--run-dir", str(run), "--episodes", "2", "--num-envs", "2", "--curve"])
    lines = (run / "eval_curve.csv").read_text().splitlines()
    assert lines[0].startswith("iteration,") and len(lines) == 1 + 2  # model_0 and model_1
    assert (run / "eval_curve.png").is_file()
