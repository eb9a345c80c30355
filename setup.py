"""Packaging hook: ship ``experiments/*.toml`` (and ``*.json``) in the package as ``gtawid/data/``.

``experiments/paper1996.toml`` stays the one source, at the top level of the checkout;
the wheel and the sdist carry it as the package data ``gtawid/data/paper1996.toml``, read
by :mod:`gtawid.io.paper` with :mod:`importlib.resources`. Everything else is declared in
``pyproject.toml``.
"""

from setuptools import find_packages, setup

setup(packages=find_packages(include=["gtawid", "gtawid.*"]) + ["gtawid.data"],
      package_dir={"gtawid.data": "experiments"},
      package_data={"gtawid.data": ["*.toml", "*.json"]})
