"""Identification: the exhaustive delay/order search kernel, the selection criteria,
least-squares fits and their results, residual diagnostics, and identify (individual and
general models of a store's experiments).
"""
