"""The ROS layer: the only modules of ``ca_tuner`` that import ``rclpy``.

``tuner_node`` (the ``tuner`` executable: online tuning over ROS), ``episode_node`` (the episode
runner shared by the tuner, ``make demo`` and the system tests) and ``replay_node`` (the
``replay_bag`` executable). Nothing is imported here: the console entry points
(:mod:`ca_tuner.entry`) install their signal handling before the ROS imports.
"""
