"""``score_bag BAG...``: step and tracking metrics of recorded runs, as a table and JSON.

Each argument is a rosbag2 bag or a folder of bags (:func:`~ca_tuner.bags.io.iter_bags`), scored
by :func:`~ca_tuner.bags.score.score_bag_path` (the step time and metrics are described there).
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
from pathlib import Path

from ca_tuner.bags.io import iter_bags
from ca_tuner.bags.score import BagScore, format_table, score_bag_path, scores_document
from ca_tuner.errors import TunerError

__all__ = ['PROG', 'build_parser', 'main']

PROG = 'score_bag'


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
            doc = scores_document(scores, failures, args.settle_band)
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
