"""The seed tree: every random stream of gtawid is a child of ``SeedSequence(seed)``.

One user seed (``--seed``, default 0) roots one tree; each random process draws from its
own branch, so no two processes share a stream and each stream does not depend on which
others are drawn::

    SeedSequence(seed)
    ├── child 0  EXCITATION   child d: excitation draw d (d = 0, 1, ... until the
    │                         cross-correlation bound is met)
    ├── child 1  NOISE        child k: the measurement noise of the paper's experiment k
    │                         (k = 1..6, its position in Table 1), or of weld k (1..N) of
    │                         a process simulated from a true model
    ├── child 2  BOOTSTRAP    child path of the model name's UTF-8 bytes: the residual
    │                         bootstrap of that model (``gtawid rga --bootstrap``)
    └── child 3  WELD         child k, child d: excitation draw d of weld k (1..N) of a
                              process simulated from a true model (``gtawid simulate
                              --process``), each weld its own design

A child is ``SeedSequence(seed, spawn_key=(branch, index, ...))``, exactly the sequence
``SeedSequence(seed).spawn(branch + 1)[branch].spawn(index + 1)[index]`` gives (tested),
without spawning the siblings.
"""

from __future__ import annotations

import numpy as np

EXCITATION = 0
NOISE = 1
BOOTSTRAP = 2
WELD = 3


def seed_sequence(seed: int, branch: int, *path: int) -> np.random.SeedSequence:
    """The node ``branch, *path`` of the tree rooted at ``SeedSequence(seed)``."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(branch), *map(int, path)))


def stream(seed: int, branch: int, *path: int) -> np.random.Generator:
    """A generator on the node ``branch, *path`` of the seed tree.

    Examples
    --------
    >>> a = stream(0, EXCITATION, 1).standard_normal()
    >>> b = np.random.default_rng(np.random.SeedSequence(0).spawn(1)[0].spawn(2)[1])
    >>> a == b.standard_normal()
    True
    """
    return np.random.default_rng(seed_sequence(seed, branch, *path))


def excitation_stream(seed: int, draw: int) -> np.random.Generator:
    """The stream of excitation draw ``draw``."""
    return stream(seed, EXCITATION, draw)


def noise_stream(seed: int, experiment: int) -> np.random.Generator:
    """The noise stream of the paper's experiment number ``experiment`` (1..6), or of a
    simulated process's weld number ``experiment`` (1..N)."""
    return stream(seed, NOISE, experiment)


def weld_excitation_stream(seed: int, weld: int, draw: int) -> np.random.Generator:
    """The stream of excitation draw ``draw`` of weld number ``weld`` (1..N)."""
    return stream(seed, WELD, weld, draw)


def bootstrap_stream(seed: int, model: str) -> np.random.Generator:
    """The bootstrap stream of the model called ``model``."""
    return stream(seed, BOOTSTRAP, *model.encode())
