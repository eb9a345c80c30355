"""The exceptions and the warning class of gtawid.

Every error meant for a user is a :class:`GtawidError` whose message is one line naming
the problem (the argument or file, the value, what was expected). The CLI turns it into
that line on standard error and exit code 2; the library never prints.
"""

from __future__ import annotations


class GtawidError(Exception):
    """An error a user can act on; ``str(err)`` is the one-line message."""


class DataFileError(GtawidError):
    """A data file (paper TOML, CSV log, models.json) is malformed or inconsistent."""


class StoreError(GtawidError):
    """An HDF5 experiment store is missing, unreadable or does not follow the schema."""


class SearchError(GtawidError):
    """A structure search cannot be run on the given data and grid."""


class PlantError(GtawidError):
    """Bad arguments to the plant (experiments, plant kind, seed, excitation)."""


class OnlineError(GtawidError):
    """Bad arguments to an on-line estimator or the real-time model (forgetting, window)."""


class AnalysisError(GtawidError):
    """A model cannot be analysed as asked (singular gain matrix, unknown model, ...)."""


class GtawidWarning(UserWarning):
    """Warnings raised by gtawid (inputs outside the permitted range, short data, ...)."""


class ControlError(GtawidError):
    """Bad controller settings, plant or scenario (unknown name, horizon, constraint)."""
