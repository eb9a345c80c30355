"""On-line identification: recursive estimators (:mod:`.estimators`) and the paper's
real-time model of Section 6, Eq. 10 (:mod:`.realtime`). No I/O here.
"""
