"""Command lines: argparse and ``main`` only, the work is in the cores; no ROS.

The offline tools ``tune_offline`` (:mod:`ca_tuner.tuning.offline`), ``score_bag``
(:mod:`ca_tuner.bags.score`) and ``evaluate`` (:mod:`ca_tuner.evaluation.report`), and the
options, plan and output lines of ``replay_bag`` (:mod:`.replay_bag`; its ``main`` starts ROS
and is :mod:`ca_tuner.ros.replay_node`).
"""
