"""``evaluate --out DIR [--quick] [--seed N] [--margins | --no-margins] [--from-tuning DIR ...]``:
the paper's experiments on our plant, one report (:mod:`ca_tuner.evaluation.report` describes its
sections and files).

Margin constraints (phase margin >= 35 deg, gain margin >= 6 dB, delay margin >= 3 ms at the
nominal plant and the 32 corners, nominal phase margin >= 45 deg) are in the tuning cost of every
robust-tuned slot and every slot with pressure feedback by default; the paper structure's
nominal slots, the paper's own tuning, are tuned without them. ``--margins`` puts them on every
slot (as before the default changed; it then meant "on" against "off"), ``--no-margins`` on none
(the earlier default).

Exit codes: 0 success, 2 bad arguments (a one-line message, no traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ca_tuner.errors import TunerError
from ca_tuner.evaluation.report import run_evaluation

__all__ = ['build_parser', 'main']

# --------------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The ``evaluate`` command line."""
    p = argparse.ArgumentParser(
        prog='evaluate',
        description='Reproduce the paper\'s experiments on the nonlinear plant core and '
                    'write OUT/report.md, OUT/report.json and figures.')
    p.add_argument('--out', required=True, help='output folder (created)')
    p.add_argument('--quick', action='store_true',
                   help='small budgets (population 8, 5 iterations, 4 corners, 1 s runs)')
    p.add_argument('--seed', type=int, default=0, help='base seed (default %(default)s)')
    p.add_argument('--from-tuning', nargs='+', default=[], metavar='DIR',
                   help='use the gains of tune_offline output folders instead of tuning '
                        'those slots (controller type, structure (k_pf among the variables) '
                        'and mode (nominal/worst) are read from tuning.json)')
    m = p.add_mutually_exclusive_group()
    m.add_argument('--margins', dest='margins', action='store_const', const='all',
                   default='except_paper_nominal',
                   help='tune every slot with the margin constraints in the cost (phase margin '
                        '>= 35 deg, gain margin >= 6 dB, delay margin >= 3 ms at the nominal '
                        'plant and the 32 corners, nominal phase margin >= 45 deg); default: '
                        'every slot but the paper structure\'s nominal ones')
    m.add_argument('--no-margins', dest='margins', action='store_const', const='none',
                   help='tune no slot with the margin constraints (the default before)')
    p.add_argument('--no-progress', action='store_true', help='no progress lines on stderr')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``evaluate`` (see ``evaluate --help``); returns the exit code (0, or 2 on bad
    arguments)."""
    parser = build_parser()
    try:
        ns = parser.parse_args(argv)
    except SystemExit as err:
        return int(err.code or 0)
    try:
        run_evaluation(Path(ns.out), quick=ns.quick, seed=ns.seed, from_tuning=ns.from_tuning,
                       progress=not ns.no_progress, margins=ns.margins,
                       command=['evaluate', *(sys.argv[1:] if argv is None else argv)])
    except TunerError as err:
        print(f'evaluate: error: {err}', file=sys.stderr)
        return 2
    return 0
