"""The mode encoder: a balanced dataset from the oracle, reconstruction, save/load."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ogmp.encoder import (
    FEATURE_NAMES,
    EncoderConfig,
    ModeEncoder,
    build_dataset,
    load_encoder,
    reference_features,
    save_encoder,
    train_encoder,
)
from ogmp.oracles import make_oracle


@pytest.fixture(scope="module")
def parkour():
    return build_dataset("parkour", make_oracle("prev"), n_variants=9, n_states=1)


def test_dataset_is_balanced_relative_and_finite(parkour):
    assert parkour.features.shape == (27, 31, len(FEATURE_NAMES))
    assert np.bincount(parkour.labels).tolist() == [9, 9, 9]
    assert np.all(np.isfinite(parkour.features))
    np.testing.assert_allclose(parkour.features[:, 0, 0:6], 0.0, atol=1e-6)  # relative to the start
    # a pace at v covers about v × 0.9 s; a jump ends h higher
    for feats, p in zip(parkour.features, parkour.params, strict=True):
        if p["mode"] == "pace":
            assert feats[-1, 0] == pytest.approx(p["v"] * 0.9, abs=0.1)
        if p["mode"] == "jump":
            assert feats[-1, 2] == pytest.approx(p["h"], abs=0.12)


def test_dive_dataset_has_all_flip_directions():
    dive = build_dataset("dive", make_oracle("li"), n_variants=4, n_states=1, horizon=20)
    flips = [p for p in dive.params if p["mode"] == "flip"]
    assert {p["direction"] for p in flips} == {"front", "back", "left", "right"}
    assert np.bincount(dive.labels).tolist() == [len(flips), len(dive) - len(flips)]


@pytest.fixture(scope="module")
def trained_parkour(parkour):
    return train_encoder(parkour, EncoderConfig(epochs=800, lr=5e-3, seed=0))


def test_reconstruction_loss_falls_tenfold(parkour, trained_parkour):
    trained, history = trained_parkour
    assert history[0] / history[-1] >= 10.0
    recon = trained.reconstruct(parkour.features)
    assert recon.shape == parkour.features.shape
    # the decoded forward distance follows the true one (it spans 0 to 1.35 m)
    error = np.abs(recon[:, -1, 0] - parkour.features[:, -1, 0])
    assert error.mean() < 0.06 and error.max() < 0.25


def test_latent_keeps_every_reference_among_its_own_mode(parkour, trained_parkour):
    """Every reference's nearest latent neighbour is of its own mode, as in the references themselves.

    (The silhouette by mode is not asserted, the project's criterion being the 1-NN accuracy: over seeds it
    ranged 0.3–0.7 for this data, whose own silhouette is about 0.2-0.26 — a pace family spread along its
    speed is long next to the gaps between modes; with the ballistic plans it came out at 0.18.)
    """
    from ogmp.encoder.report import nearest_neighbour_accuracy, silhouette

    flat = parkour.normalized().reshape(len(parkour), -1)
    assert nearest_neighbour_accuracy(flat, parkour.labels) == 1.0  # the oracle's references: separable
    z = trained_parkour[0].encode_features(parkour.features)
    assert nearest_neighbour_accuracy(z, parkour.labels) == 1.0
    assert -1.0 <= silhouette(z, parkour.labels) <= 1.0


def test_nearest_neighbour_accuracy_by_hand():
    from ogmp.encoder.report import nearest_neighbour_accuracy

    # on a line 0, 1 | 1.4, 5: point 1's nearest is 1.4 (the other label), the rest are right
    z = np.array([[0.0], [1.0], [1.4], [5.0]])
    assert nearest_neighbour_accuracy(z, np.array([0, 0, 1, 1])) == pytest.approx(0.5)  # 1 and 1.4 both wrong


def test_training_is_seeded(parkour):
    a, ha = train_encoder(parkour, EncoderConfig(epochs=5, seed=3))
    b, hb = train_encoder(parkour, EncoderConfig(epochs=5, seed=3))
    assert ha == hb
    for pa, pb in zip(a.model.parameters(), b.model.parameters(), strict=True):
        assert torch.equal(pa, pb)


def test_save_load_round_trip(parkour, tmp_path):
    trained, _ = train_encoder(parkour, EncoderConfig(epochs=3, latent=3, hidden=16))
    path = save_encoder(tmp_path / "enc" / "encoder.pt", trained)
    assert not list(path.parent.glob(".*.tmp"))  # written atomically, nothing left behind
    loaded = load_encoder(path)
    np.testing.assert_allclose(loaded.encode_features(parkour.features), trained.encode_features(parkour.features))
    ref = make_oracle("prev").query(np.r_[0, 0, 0.4956, 1, 0, 0, 0, np.zeros(6)], "pace", {"v": 1.0})
    assert loaded.encode(ref).shape == (3,)
    np.testing.assert_allclose(loaded.encode(ref), trained.encode_features(reference_features(ref)))
    with pytest.raises(ValueError, match="path: no encoder file"):
        load_encoder(tmp_path / "missing.pt")


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="latent"):
        ModeEncoder(latent=0)
    with pytest.raises(ValueError, match="epochs"):
        EncoderConfig(epochs=0)
    with pytest.raises(ValueError, match=r"x: expected shape \(B, T, 13\)"):
        ModeEncoder().encode(torch.zeros(2, 5, 4))
    with pytest.raises(ValueError, match="task: unknown task 'swim'"):
        build_dataset("swim", make_oracle("li"))


def test_silhouette_of_separated_and_mixed_clusters():
    from ogmp.encoder.report import silhouette

    rng = np.random.default_rng(0)
    tight = np.concatenate([rng.normal(0, 0.01, (10, 2)), rng.normal(5, 0.01, (10, 2))])
    labels = np.repeat([0, 1], 10)
    assert silhouette(tight, labels) > 0.99
    # by hand: points 0, 1 | 3 on a line: s(0) = (3 - 1) / 3, s(1) = (2 - 1) / 2, s(3) = 0 (a singleton)
    line = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    assert silhouette(line, np.array([0, 0, 1])) == pytest.approx(((3 - 1) / 3 + (2 - 1) / 2 + 0) / 3)


def test_cli_writes_encoder_figures_and_summary(tmp_path):
    import json

    from ogmp.cli.encoder import main

    main(["--task", "dive", "--variants", "2", "--states", "1", "--epochs", "3", "--out", str(tmp_path)])
    for name in ("encoder.pt", "latent.png", "reconstruction.png", "summary.json"):
        assert (tmp_path / name).is_file(), name
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["n_references"] == 2 * 4 + 2 and np.isfinite(summary["loss_final"])
    assert load_encoder(tmp_path / "encoder.pt").modes == ("flip", "settle")
