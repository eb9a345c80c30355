"""The core: signals (:class:`Experiment`), the MA model and lagged regressors. No I/O:
nothing here opens a file or imports h5py, pandas or matplotlib at import time.
"""
