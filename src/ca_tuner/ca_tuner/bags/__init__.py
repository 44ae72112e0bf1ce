"""The bag layer (rosbags, no rclpy): writing and reading episode bags, a bag as a
:class:`~ca_tuner.records.Trace`, scoring of a recorded run and the replay schedule.

The public names are re-exported here and imported on first use (PEP 562,
:mod:`pneu_util.lazy`), so that importing
one module of the layer does not import the others.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pneu_util.lazy import lazy_exports

if TYPE_CHECKING:
    from ca_tuner.bags.io import (
        INCOMPLETE_SUFFIX,
        STORAGES,
        TOPIC_TYPES,
        BagMessages,
        BagWriter,
        iter_bags,
        messages_to_trace,
        pneu_typestore,
        read_messages,
        read_trace,
    )
    from ca_tuner.bags.replay import ReplayClock, ReplayCursor, replay_plan, replay_schedule
    from ca_tuner.bags.score import (
        BagScore,
        find_step_time,
        format_table,
        score_bag_path,
        score_trace,
    )

_EXPORTS = {
    'BagMessages': 'ca_tuner.bags.io',
    'BagScore': 'ca_tuner.bags.score',
    'BagWriter': 'ca_tuner.bags.io',
    'INCOMPLETE_SUFFIX': 'ca_tuner.bags.io',
    'ReplayClock': 'ca_tuner.bags.replay',
    'ReplayCursor': 'ca_tuner.bags.replay',
    'STORAGES': 'ca_tuner.bags.io',
    'TOPIC_TYPES': 'ca_tuner.bags.io',
    'find_step_time': 'ca_tuner.bags.score',
    'format_table': 'ca_tuner.bags.score',
    'iter_bags': 'ca_tuner.bags.io',
    'messages_to_trace': 'ca_tuner.bags.io',
    'pneu_typestore': 'ca_tuner.bags.io',
    'read_messages': 'ca_tuner.bags.io',
    'read_trace': 'ca_tuner.bags.io',
    'replay_plan': 'ca_tuner.bags.replay',
    'replay_schedule': 'ca_tuner.bags.replay',
    'score_bag_path': 'ca_tuner.bags.score',
    'score_trace': 'ca_tuner.bags.score',
}

__all__ = ['BagMessages', 'BagScore', 'BagWriter', 'INCOMPLETE_SUFFIX', 'ReplayClock',
           'ReplayCursor', 'STORAGES', 'TOPIC_TYPES', 'find_step_time', 'format_table',
           'iter_bags', 'messages_to_trace', 'pneu_typestore', 'read_messages', 'read_trace',
           'replay_plan', 'replay_schedule', 'score_bag_path', 'score_trace']

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
