"""Command lines of the offline tools: argparse and ``main`` only, the work is in the cores.

``tune_offline`` (:mod:`ca_tuner.tuning.offline`), ``score_bag`` (:mod:`ca_tuner.bags.score`)
and ``evaluate`` (:mod:`ca_tuner.evaluation.report`).
"""
