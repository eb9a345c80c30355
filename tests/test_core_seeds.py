"""Tests of gtawid.core.seeds: one tree of streams, no two processes sharing one.

The old scheme drew excitation draw d and experiment d's noise both from
``default_rng([seed, d])``: the same numbers. The oracle here is numpy's own
``SeedSequence(seed).spawn``.
"""

from __future__ import annotations

import numpy as np
import pytest

from gtawid.core.seeds import (BOOTSTRAP, EXCITATION, NOISE, bootstrap_stream,
                               excitation_stream, noise_stream, seed_sequence)
from gtawid.io.paper import load_paper
from gtawid.sim.excitation import ExcitationSpec, design_excitation
from gtawid.sim.ma_plant import simulate_experiments


@pytest.mark.parametrize("seed", [0, 7, 2**40])
def test_nodes_are_spawned_children(seed):
    for branch, index in [(EXCITATION, 0), (EXCITATION, 3), (NOISE, 1), (NOISE, 6)]:
        root = np.random.SeedSequence(seed)          # spawn() counts: a fresh root each
        want = root.spawn(branch + 1)[branch].spawn(index + 1)[index]
        got = seed_sequence(seed, branch, index)
        assert np.array_equal(got.generate_state(8), want.generate_state(8))
    # spawn() is stateful: a fresh root for the bootstrap path
    node = np.random.SeedSequence(seed).spawn(BOOTSTRAP + 1)[BOOTSTRAP]
    for b in b"general":
        node = node.spawn(b + 1)[b]
    assert np.array_equal(seed_sequence(seed, BOOTSTRAP, *b"general").generate_state(8),
                          node.generate_state(8))


def test_excitation_draw_and_experiment_noise_never_share_a_stream():
    """The first numbers of excitation draws 0-7, experiments 0-7's noise and three
    bootstraps are all distinct; and neither draw d nor experiment d's noise is the old
    scheme's ``default_rng([0, d])`` any more (the stream both of them used to draw)."""
    draws = {d: excitation_stream(0, d).random(16) for d in range(8)}
    noises = {k: noise_stream(0, k).random(16) for k in range(8)}
    boots = {n: bootstrap_stream(0, n).random(16) for n in ("1", "2", "general")}
    everything = list(draws.values()) + list(noises.values()) + list(boots.values())
    firsts = {float(a[0]) for a in everything}
    assert len(firsts) == len(everything)
    # the old collision: both streams were this one
    for d in range(8):
        old = np.random.default_rng([0, d]).random(16)
        assert not np.isin(draws[d], old).any() and not np.isin(noises[d], old).any(), d


def test_simulated_noise_comes_from_the_noise_branch():
    paper = load_paper()
    u = np.tile([[paper.operating_point["current"]], [paper.operating_point["arc_length"]]],
                paper.samples)
    clean, = simulate_experiments(paper, u, experiments=["2"], noise=False, seed=5)
    noisy, = simulate_experiments(paper, u, experiments=["2"], noise=True, seed=5)
    sigma = np.array([noisy.true_model.outputs[o].sigma for o in noisy.output_names])
    want = noise_stream(5, 2).standard_normal(clean.outputs.shape) * sigma[:, None]
    m = noisy.measured
    np.testing.assert_allclose((noisy.outputs - clean.outputs)[m], want[m], rtol=1e-12,
                               atol=1e-12)


def test_the_excitation_is_drawn_from_the_excitation_branch(monkeypatch):
    import gtawid.sim.excitation as excitation

    calls = []

    def recording(seed, draw):
        calls.append((seed, draw))
        return excitation_stream(seed, draw)

    monkeypatch.setattr(excitation, "excitation_stream", recording)
    paper = load_paper()
    exc = design_excitation(ExcitationSpec(seed=3, samples=paper.samples, max_xcorr=0.2),
                            paper)
    assert calls == [(3, d) for d in range(exc.draws)] and exc.draws > 1
