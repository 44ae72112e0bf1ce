"""Bring-up of a simulated pneu-servo axis: ``plant_sim`` + ``controller`` together.

* :mod:`pneu_bringup.bringup`: the ``sim_axis`` program (supervised processes or both nodes
  composed in one process), :class:`~pneu_bringup.bringup.Supervisor`,
  :func:`~pneu_bringup.bringup.node_commands`.
* :mod:`pneu_bringup.entry`: the console entry point (signal handling before the heavy
  imports).
* ``launch/sim_axis.launch.py``: the same two nodes for ``ros2 launch`` on a full ROS 2 install.

The package itself imports nothing, so that the entry point stays light; import from the
modules.
"""
