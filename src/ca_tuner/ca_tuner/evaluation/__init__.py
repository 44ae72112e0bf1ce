"""The evaluation layer: the paper's experiments on the plant core and the ``evaluate`` report
(experiments, limits and linear analysis, figures, Markdown). No ROS.

The public names are re-exported here and imported on first use (PEP 562,
:mod:`pneu_util.lazy`), so that importing
one module of the layer does not import the others.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pneu_util.lazy import lazy_exports

if TYPE_CHECKING:
    from ca_tuner.evaluation.analysis import disturbance_recovery
    from ca_tuner.evaluation.common import PAPER_TABLE5, Budget
    from ca_tuner.evaluation.report import run_evaluation
    from ca_tuner.scoring.floor import bang_bang_limit
    from ca_tuner.scoring.margins import linearize_controller, loop_tf

_EXPORTS = {
    'Budget': 'ca_tuner.evaluation.common',
    'PAPER_TABLE5': 'ca_tuner.evaluation.common',
    'bang_bang_limit': 'ca_tuner.scoring.floor',
    'disturbance_recovery': 'ca_tuner.evaluation.analysis',
    'linearize_controller': 'ca_tuner.scoring.margins',
    'loop_tf': 'ca_tuner.scoring.margins',
    'run_evaluation': 'ca_tuner.evaluation.report',
}

__all__ = ['Budget', 'PAPER_TABLE5', 'bang_bang_limit', 'disturbance_recovery',
           'linearize_controller', 'loop_tf', 'run_evaluation']

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
