"""``score_bag BAG...``: step and tracking metrics of recorded runs, as a table and JSON.

Each argument is a rosbag2 bag (a directory with ``metadata.yaml``, mcap or sqlite3, written by
:class:`~ca_tuner.bag.BagWriter` or by ``ros2 bag record``) or a folder of bags, which expands to
every bag inside it (:func:`~ca_tuner.bag.iter_bags`). Every bag is read into a
:class:`~ca_tuner.trace.Trace` and scored with :func:`~ca_tuner.metrics.step_metrics` and
:func:`~ca_tuner.metrics.tracking_metrics`, exactly as a simulation would be.

The step time is found by :func:`find_step_time`: the first sample whose setpoint differs from
the first sample's, or the first sample itself when the setpoint is constant over the record
(the setpoint was applied before or with the first state, and ``y`` starts elsewhere). A record
whose position already starts at a constant setpoint has no step: its step size is 0 and the
rise time, settling time and overshoot are NaN.

A broken bag never stops the others: it gets one line ``score_bag: error: <bag>: <reason>``
on stderr and the exit code becomes 1. Exit codes: 0 every bag scored, 1 some bag failed,
2 bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .bag import iter_bags, messages_to_trace, read_messages
from .errors import TunerError
from .jsonio import json_value
from .metrics import StepMetrics, TrackingMetrics, step_metrics, tracking_metrics
from .trace import Trace

PROG = 'score_bag'
#: version of the JSON document written by ``--json``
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
        Step-response metrics (see :mod:`ca_tuner.metrics`).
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
        default of :func:`~ca_tuner.metrics.step_metrics`.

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
        :func:`~ca_tuner.bag.read_messages`).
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
        cells = [row[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(row[1:], widths[1:])]
        lines.append('  '.join(cells).rstrip())
    return '\n'.join(lines)


def _one_line(err: BaseException) -> str:
    text = ' '.join(str(err).split())
    return text if isinstance(err, TunerError) else f'{type(err).__name__}: {text}'


def _settle_band(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 < value < 1.0:
        msg = f'must be a fraction in (0, 1), got {text!r}'
        raise argparse.ArgumentTypeError(msg)
    return value


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface of ``score_bag``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Step and tracking metrics of rosbag2 bags of pneu-servo runs.',
        epilog='Exit codes: 0 every bag scored, 1 some bag failed, 2 bad arguments.',
    )
    parser.add_argument('bags', nargs='+', metavar='BAG',
                        help='bag directory, or a folder of bags (each bag inside it)')
    parser.add_argument('--namespace', metavar='NS', default=None,
                        help="namespace of the episode topics, e.g. /axis1 (default: the only "
                             "one in the bag; '/' for the root)")
    parser.add_argument('--settle-band', type=_settle_band, default=0.02, metavar='FRACTION',
                        help='settling band as a fraction of the step size (default 0.02)')
    parser.add_argument('--json', metavar='FILE', default=None,
                        help="write the scores as JSON to FILE ('-' for stdout, which then "
                             'holds only the JSON)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``score_bag``; returns the exit code (0 all scored, 1 a bag failed, 2 bad args)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: 0 for --help, 2 for bad arguments
        return int(exc.code or 0)
    scores: list[BagScore] = []
    failures: list[dict[str, str]] = []
    try:
        for path in iter_bags(args.bags):
            try:
                scores.append(score_bag_path(
                    path, namespace=args.namespace, settle_band=args.settle_band))
            except Exception as err:  # one line per bag, never a traceback
                reason = _one_line(err)
                failures.append({'bag': str(path), 'error': reason})
                print(f'{PROG}: error: {path}: {reason}', file=sys.stderr, flush=True)
        if args.json != '-' and scores:
            print(format_table(scores), flush=True)
        if args.json is not None:
            doc = {
                'version': JSON_VERSION,
                'settle_band': args.settle_band,
                'bags': [s.to_dict() for s in scores],
                'failed': failures,
            }
            text = json.dumps(doc, indent=2, allow_nan=False) + '\n'
            if args.json == '-':
                sys.stdout.write(text)
                sys.stdout.flush()
            else:
                try:
                    Path(args.json).write_text(text)
                except OSError as err:
                    print(f'{PROG}: error: {args.json}: cannot write JSON: {_one_line(err)}',
                          file=sys.stderr)
                    return 1
    except BrokenPipeError:  # e.g. piped into `head`: silence the flush at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except KeyboardInterrupt:
        return 130
    return 1 if failures else 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
