"""Cultural algorithm tuner, metrics and cost functions, bag scoring and replay, offline and
online tuning of the IT2-FLC.

Subpackages by layer (each imports only the ones above it in this list):

* :mod:`ca_tuner.records`, :mod:`ca_tuner.errors`, :mod:`ca_tuner.jsonio`: shared records,
  error classes and JSON helpers;
* :mod:`ca_tuner.optim`: search space, cultural algorithm, baselines;
* :mod:`ca_tuner.scoring`: metrics, setpoint profiles, closed-loop simulator, costs;
* :mod:`ca_tuner.bags`: bag I/O, scoring of recorded runs, replay schedule;
* :mod:`ca_tuner.tuning`: offline and online tuning;
* :mod:`ca_tuner.evaluation`: the ``evaluate`` report;
* :mod:`ca_tuner.ros`: the nodes (the only modules importing ``rclpy``);
* :mod:`ca_tuner.cli`: command lines of ``tune_offline``, ``score_bag``, ``evaluate``.

Nothing is imported here, so that the console entry points (:mod:`ca_tuner.entry`) start light.
"""
