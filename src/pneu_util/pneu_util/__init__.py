"""ROS plumbing shared by the pneu-servo node shells (no control logic lives here).

* :mod:`pneu_util.early`: signal handlers from a program's first line (standard library only);
  the console entry points start through it.
* :mod:`pneu_util.lifecycle`: start-up without rclpy's signal handlers, a spin loop that stops
  between callbacks, the nodes' ``on_shutdown`` hooks: Ctrl-C and SIGTERM end every executable
  with exit code 0 and no traceback, the axis left safe.
* :mod:`pneu_util.stamps`: header stamps as integer nanoseconds.

The package itself imports nothing, so that importing :mod:`pneu_util.early` stays light;
import from the modules.
"""
