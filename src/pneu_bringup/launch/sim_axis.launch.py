"""Simulated axis: plant_sim + controller in one namespace (real ROS 2 installs).

ros2 launch pneu_bringup sim_axis.launch.py namespace:=axis1 clock_mode:=lockstep \
    params_file:=/path/controller.yaml

Without ``launch`` (pip-only machines), ``ros2 run pneu_bringup sim_axis`` (or the
installed ``lib/pneu_bringup/sim_axis``) brings up the same two nodes.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context, *args, **kwargs):
    ns = LaunchConfiguration('namespace').perform(context)
    mode = LaunchConfiguration('clock_mode').perform(context)
    params_file = LaunchConfiguration('params_file').perform(context)
    lockstep = mode == 'lockstep'
    # several lockstep axes in one graph: each has its own clock under its namespace
    remap = [('/clock', f"/{ns.strip('/')}/clock")] if (ns.strip('/') and lockstep) else []
    ctrl_params = [{'use_sim_time': lockstep}]
    if params_file:
        ctrl_params.insert(0, params_file)
    return [
        Node(package='pneu_plant_sim', executable='plant_sim', name='plant_sim', namespace=ns,
             parameters=[{'clock_mode': mode}], remappings=remap, output='screen'),
        Node(package='it2flc_controller', executable='controller', name='controller',
             namespace=ns, parameters=ctrl_params, remappings=remap, output='screen'),
    ]


def generate_launch_description():
    """plant_sim and controller of one axis, with the launch arguments below."""
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='', description='axis namespace'),
        DeclareLaunchArgument('clock_mode', default_value='realtime',
                              description="'realtime' or 'lockstep'"),
        DeclareLaunchArgument('params_file', default_value='',
                              description='controller parameter YAML (e.g. from tune_offline)'),
        OpaqueFunction(function=_nodes),
    ])
