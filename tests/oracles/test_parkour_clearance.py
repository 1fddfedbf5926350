"""Parkour references clear the tracks: kinematic replay in the parkour scene, queries chained along
seeded training tracks (each from the previous reference's end state), MuJoCo's contact sensors read."""

from __future__ import annotations

import warnings

import pytest

from ogmp.envs.replay import replay_track_queries
from ogmp.oracles import OracleWarning, make_oracle
from ogmp.oracles.plan import ModeTiming


def chained_contacts(oracle, tracks: int, seed: int = 0) -> tuple[int, int, int, int]:
    """(samples with a non-foot body in contact, samples, flight samples in contact, flight samples) over
    every mode of :func:`replay_track_queries`."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OracleWarning)
        rows = replay_track_queries(oracle, tracks, seed=seed)
    return tuple(int(sum(row[i] for row in rows.values())) for i in range(4))


@pytest.mark.parametrize("name", ["li", "prev"])
def test_the_plans_clear_blocks_gaps_and_ditches(name):
    """Ξ_li's hops (apex and landing moved until the body envelope clears, the feet on the planned surface)
    and Ξ_prev's tracking of them: no non-foot contact in flight and well under 1 % of all samples over 12
    tracks (the session-start plans: 9.9 % and 15.5 % over 50 tracks, mostly jumps)."""
    contacts, samples, flight_contacts, flight = chained_contacts(make_oracle(name), 12)
    assert flight > 500 and samples > 2000
    assert flight_contacts == 0
    assert contacts / samples < 0.005


def test_the_papers_straight_segment_hops_go_through_the_blocks():
    paper = make_oracle("li", timing=ModeTiming(flip_schedule="fixed", hop_profile="linear"))
    contacts, samples, flight_contacts, _ = chained_contacts(paper, 12)
    assert flight_contacts > 20 and contacts / samples > 0.03
