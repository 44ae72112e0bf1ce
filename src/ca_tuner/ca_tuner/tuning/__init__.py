"""The tuning layer: offline tuning against the plant core (the run of ``tune_offline``) and the
online tuning state machine driven by recorded episodes (the core of the ``tuner`` node). No ROS.

The public names are re-exported here and imported on first use (PEP 562,
:mod:`pneu_util.lazy`), so that importing
one module of the layer does not import the others.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pneu_util.lazy import lazy_exports

if TYPE_CHECKING:
    from ca_tuner.tuning.offline import (OfflineSetup, load_params_yaml, offline_space,
                                         run_offline, write_params_yaml)
    from ca_tuner.tuning.online import (EpisodeRecord, OnlineTuning, bag_cost, candidate_params,
                                        trace_cost)

_EXPORTS = {
    'EpisodeRecord': 'ca_tuner.tuning.online',
    'OfflineSetup': 'ca_tuner.tuning.offline',
    'OnlineTuning': 'ca_tuner.tuning.online',
    'bag_cost': 'ca_tuner.tuning.online',
    'candidate_params': 'ca_tuner.tuning.online',
    'load_params_yaml': 'ca_tuner.tuning.offline',
    'offline_space': 'ca_tuner.tuning.offline',
    'run_offline': 'ca_tuner.tuning.offline',
    'trace_cost': 'ca_tuner.tuning.online',
    'write_params_yaml': 'ca_tuner.tuning.offline',
}

__all__ = ['EpisodeRecord', 'OfflineSetup', 'OnlineTuning', 'bag_cost', 'candidate_params',
           'load_params_yaml', 'offline_space', 'run_offline', 'trace_cost', 'write_params_yaml']

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
