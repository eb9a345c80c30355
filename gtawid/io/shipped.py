"""The TOMLs shipped with gtawid (``experiments/*.toml``): where they are read from.

:func:`data_file` finds one in an installed wheel (package data) or in the checkout;
:data:`PAPER_FORMAT` is the ``format`` of the paper's data file. Both live here, apart
from :mod:`gtawid.io.paper`, so that :mod:`gtawid.io.process` reads the default process
without importing the paper's tables (``gtawid fit`` starts quicker).
"""

from __future__ import annotations

from pathlib import Path

PAPER_FORMAT = "gtawid.paper/1"
"""The ``format`` of the paper's data file, ``experiments/paper1996.toml``."""


def data_file(name: str) -> Path:
    """A TOML of ``experiments/``: package data of an installed wheel, else the checkout's.

    A wheel or sdist carries ``experiments/*.toml`` as ``gtawid/data/*.toml`` (``setup.py``
    maps it there at build time); an editable install or a plain checkout reads the one
    source, ``experiments/NAME``, beside the package. The package's folder is the one
    this module is in (what ``importlib.resources.files("gtawid")`` gives for a package
    on disk, without importing it: about 10 ms of every command's start).

    Examples
    --------
    >>> data_file("paper1996.toml").name
    'paper1996.toml'
    """
    packaged = Path(__file__).parent.parent / "data" / name
    if packaged.is_file():
        return packaged
    return Path(__file__).resolve().parents[2] / "experiments" / name
