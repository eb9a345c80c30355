"""Files: the HDF5 experiment store, CSV logs, models files, the paper's data, and safe
(atomic, never-overwrite) writing. With :mod:`gtawid.workflows`, the only code that opens files.
"""
