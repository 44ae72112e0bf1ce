"""The tuning layer: offline tuning against the plant core (the run of ``tune_offline``) and the
online tuning state machine driven by recorded episodes (the core of the ``tuner`` node), with the
rules that judge an online episode, the driving and recording of episodes, the tuner's settings
and its run over live axes. No ROS.

The public names are re-exported here and imported on first use (PEP 562,
:mod:`pneu_util.lazy`), so that importing
one module of the layer does not import the others.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pneu_util.lazy import lazy_exports

if TYPE_CHECKING:
    from ca_tuner.tuning.episode_driver import EpisodeDriver
    from ca_tuner.tuning.episode_monitor import ProfileMonitor, SafetyLimits, StepWindowMonitor
    from ca_tuner.tuning.offline import (
        OfflineSetup,
        load_params_yaml,
        offline_space,
        run_offline,
        write_params_yaml,
    )
    from ca_tuner.tuning.online import (
        EpisodeRecord,
        OnlineTuning,
        bag_cost,
        candidate_params,
        trace_cost,
    )
    from ca_tuner.tuning.settings import check_settings, retry_invalid
    from ca_tuner.tuning.tuner_run import TunerRun

_EXPORTS = {
    'EpisodeDriver': 'ca_tuner.tuning.episode_driver',
    'EpisodeRecord': 'ca_tuner.tuning.online',
    'OfflineSetup': 'ca_tuner.tuning.offline',
    'OnlineTuning': 'ca_tuner.tuning.online',
    'ProfileMonitor': 'ca_tuner.tuning.episode_monitor',
    'SafetyLimits': 'ca_tuner.tuning.episode_monitor',
    'StepWindowMonitor': 'ca_tuner.tuning.episode_monitor',
    'bag_cost': 'ca_tuner.tuning.online',
    'candidate_params': 'ca_tuner.tuning.online',
    'check_settings': 'ca_tuner.tuning.settings',
    'load_params_yaml': 'ca_tuner.tuning.offline',
    'offline_space': 'ca_tuner.tuning.offline',
    'retry_invalid': 'ca_tuner.tuning.settings',
    'run_offline': 'ca_tuner.tuning.offline',
    'TunerRun': 'ca_tuner.tuning.tuner_run',
    'trace_cost': 'ca_tuner.tuning.online',
    'write_params_yaml': 'ca_tuner.tuning.offline',
}

__all__ = ['EpisodeDriver', 'EpisodeRecord', 'OfflineSetup', 'OnlineTuning', 'ProfileMonitor',
           'SafetyLimits', 'StepWindowMonitor', 'TunerRun', 'bag_cost', 'candidate_params',
           'check_settings', 'load_params_yaml', 'offline_space', 'retry_invalid', 'run_offline',
           'trace_cost', 'write_params_yaml']

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
