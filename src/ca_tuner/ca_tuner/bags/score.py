"""Scoring of recorded runs (the core of ``score_bag``): step and tracking metrics of a bag.

A bag is a rosbag2 bag (a directory with ``metadata.yaml``, mcap or sqlite3, written by
:class:`~ca_tuner.bags.io.BagWriter` or by ``ros2 bag record``); a folder of bags expands to
every bag inside it (:func:`~ca_tuner.bags.io.iter_bags`). Every bag is read into a
:class:`~ca_tuner.records.Trace` and scored with :func:`~ca_tuner.scoring.metrics.step_metrics`
and :func:`~ca_tuner.scoring.metrics.tracking_metrics`, exactly as a simulation would be.

The step time is found by :func:`find_step_time`: the first sample whose setpoint differs from
the first sample's, or the first sample itself when the setpoint is constant over the record
(the setpoint was applied before or with the first state, and ``y`` starts elsewhere). A record
whose position already starts at a constant setpoint has no step: its step size is 0 and the
rise time, settling time and overshoot are NaN.

The command line (table, JSON, exit codes) is :mod:`ca_tuner.cli.score_bag`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ca_tuner.bags.io import messages_to_trace, read_messages
from ca_tuner.errors import TunerError
from ca_tuner.jsonio import json_value
from ca_tuner.records import StepMetrics, Trace, TrackingMetrics
from ca_tuner.scoring.metrics import step_metrics, tracking_metrics

__all__ = ['COLUMNS', 'JSON_VERSION', 'BagScore', 'find_step_time', 'format_table',
           'score_bag_path', 'score_trace', 'scores_document']

#: version of the JSON document written by ``score_bag --json``
JSON_VERSION = 1


@dataclass(frozen=True)
class BagScore:
    """The metrics of one bag.

    Parameters
    ----------
    bag : Path
        Bag path, as expanded from the arguments.
    namespace : str
        Namespace of the episode topics that were scored (``''`` for the root).
    samples : int
        Number of state samples in the trace [-].
    duration_s : float
        Duration of the trace [s].
    missing_commands : int
        State samples without a valve command of the same stamp [-].
    step : StepMetrics
        Step-response metrics (see :mod:`ca_tuner.scoring.metrics`).
    tracking : TrackingMetrics
        RMS and peak tracking error [m] over the whole trace.
    """

    bag: Path
    namespace: str
    samples: int
    duration_s: float
    missing_commands: int
    step: StepMetrics
    tracking: TrackingMetrics

    def to_dict(self) -> dict[str, Any]:
        """The score as a JSON-ready dict (non-finite floats encoded, see :func:`json_value`)."""
        return {
            'bag': str(self.bag),
            'namespace': self.namespace,
            'samples': self.samples,
            'duration_s': json_value(self.duration_s),
            'missing_commands': self.missing_commands,
            'metrics': {k: json_value(v) for k, v in self.step.to_dict().items()},
            'tracking': {k: json_value(v) for k, v in self.tracking._asdict().items()},
        }


def find_step_time(trace: Trace) -> float:
    """Step time [s] of a trace: the first setpoint change, else the first sample.

    Parameters
    ----------
    trace : Trace
        The run.

    Returns
    -------
    float
        ``t_s`` of the first sample whose setpoint differs from ``setpoint_m[0]``, or
        ``t_s[0]`` if the setpoint is constant (the step was applied at the start). Equals the
        default of :func:`~ca_tuner.scoring.metrics.step_metrics`.

    Raises
    ------
    TunerError
        If the setpoint first changes at the last sample (no response recorded).
    """
    changed = np.flatnonzero(trace.setpoint_m != trace.setpoint_m[0])
    if changed.size == 0:
        return float(trace.t_s[0])
    k = int(changed[0])
    if k == len(trace) - 1:
        msg = (f'the setpoint changes only at the last sample (t = {float(trace.t_s[k])!r} s): '
               'no response recorded')
        raise TunerError(msg)
    return float(trace.t_s[k])


def score_trace(
    trace: Trace, *, settle_band: float = 0.02, with_commands: bool = True,
    with_saturation: bool = True,
) -> tuple[StepMetrics, TrackingMetrics]:
    """Step and tracking metrics of a trace, as :func:`score_bag_path` computes them.

    Parameters
    ----------
    trace : Trace
        The run.
    settle_band : float
        Settling band as a fraction of the step size [-].
    with_commands : bool
        Pass the commands (efforts); False when the bag has no valve commands at all.
    with_saturation : bool
        Pass the saturation flags; False when the bag has no controller diagnostics.
    """
    step = step_metrics(
        trace.t_s, trace.setpoint_m, trace.position_m,
        trace.command_v if with_commands else None,
        step_time=find_step_time(trace),
        saturated=trace.saturated if with_saturation else None,
        settle_band=settle_band,
    )
    return step, tracking_metrics(trace.t_s, trace.setpoint_m, trace.position_m)


def score_bag_path(
    path: Path | str, *, namespace: str | None = None, settle_band: float = 0.02
) -> BagScore:
    """Read one bag and score it.

    The efforts are NaN if the bag has no valve commands, and ``inf`` if some state has no
    command of its stamp (see ``missing_commands``); the saturation share is NaN without
    controller diagnostics (``controller_state``).

    Raises
    ------
    BagError
        The bag cannot be read or lacks the episode topics (see
        :func:`~ca_tuner.bags.io.read_messages`).
    TunerError
        The trace cannot be scored (e.g. the setpoint changes only at the last sample).
    """
    messages = read_messages(path, namespace=namespace)
    trace = messages_to_trace(messages)
    step, tracking = score_trace(
        trace, settle_band=settle_band,
        with_commands=bool(messages.topics['valve_command']),
        with_saturation=bool(messages.topics['controller_state']),
    )
    return BagScore(
        bag=Path(path),
        namespace=messages.namespace,
        samples=len(trace),
        duration_s=float(trace.t_s[-1] - trace.t_s[0]),
        missing_commands=int(np.count_nonzero(np.isnan(trace.command_v))),
        step=step,
        tracking=tracking,
    )


# ------------------------------------------------------------------------------ output
COLUMNS: list[tuple[str, str]] = [
    ('bag', ''), ('samples', ''), ('ISE', 'm^2 s'), ('IAE', 'm s'), ('rise', 's'),
    ('settling', 's'), ('overshoot', '%'), ('ss error', 'm'), ('effort', 'V^2 s'),
    ('sat share', '-'), ('missing cmd', ''),
]


def _fmt(x: float) -> str:
    return f'{x:.4g}' if math.isfinite(x) else ('nan' if math.isnan(x) else 'inf')


def format_table(scores: Sequence[BagScore]) -> str:
    """A plain-text table, one row per bag, units in the header."""
    head = [name if not unit else f'{name} [{unit}]' for name, unit in COLUMNS]
    rows = [
        [str(s.bag), str(s.samples), _fmt(s.step.ise_m2s), _fmt(s.step.iae_ms),
         _fmt(s.step.rise_time_s), _fmt(s.step.settling_time_s), _fmt(s.step.overshoot_pct),
         _fmt(s.step.steady_state_error_m), _fmt(s.step.effort_v2s),
         _fmt(s.step.saturation_share), str(s.missing_commands)]
        for s in scores
    ]
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = []
    for row in [head, *rows]:
        cells = [row[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(row[1:], widths[1:],
                                                                        strict=True)]
        lines.append('  '.join(cells).rstrip())
    return '\n'.join(lines)


def scores_document(scores: Sequence[BagScore], failures: Sequence[dict[str, str]],
                    settle_band: float) -> dict[str, Any]:
    """The strict-JSON document of ``score_bag --json``: version, band, scores, failures."""
    return {
        'version': JSON_VERSION,
        'settle_band': settle_band,
        'bags': [s.to_dict() for s in scores],
        'failed': list(failures),
    }
