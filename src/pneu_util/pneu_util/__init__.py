"""ROS plumbing shared by the pneu-servo node shells (no control logic lives here).

* :mod:`pneu_util.lifecycle`: start-up without rclpy's signal handlers, a spin loop that stops
  between callbacks, the nodes' ``on_shutdown`` hooks: Ctrl-C and SIGTERM end every executable
  with exit code 0 and no traceback, the axis left safe.
* :mod:`pneu_util.stamps`: header stamps as integer nanoseconds.
"""

from .lifecycle import ShutdownSignals, init, make_executor, quiet_after_shutdown, run_nodes, spin
from .stamps import stamp_msg, stamp_ns

__all__ = ['ShutdownSignals', 'init', 'make_executor', 'quiet_after_shutdown', 'run_nodes',
           'spin', 'stamp_msg', 'stamp_ns']
