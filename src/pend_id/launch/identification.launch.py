"""Simulated identification: plant_sim, a controller with its output remapped to pwm_ctrl, and the
identifier in ``on_controller`` mode adding the excitation, each from its YAML parameter file.

    ros2 launch pend_id identification.launch.py controller:=lqr params_file:=my.yaml
    ros2 service call /lqr/enable std_srvs/srv/SetBool '{data: true}'
    ros2 service call /identifier/start std_srvs/srv/Trigger

``params_file``: an extra YAML file (keys ``/**:``) applied after the defaults, to every node.
``lockstep``: the plant waits for each command (deterministic). The same graph without ``launch``:
``pend-graph identification --controller lqr --params-file my.yaml``.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

CONTROLLER_FILES = {'lqr': 'lqr.yaml', 'smc': 'smc.yaml', 'cascade_pidf': 'cascade_armax.yaml'}


def share(package, name):
    return os.path.join(get_package_share_directory(package), 'config', name)


def _nodes(context):
    controller = LaunchConfiguration('controller').perform(context)
    extra = [f for f in [LaunchConfiguration('params_file').perform(context)] if f]
    lockstep = LaunchConfiguration('lockstep').perform(context) == 'true'
    return [
        Node(package='pend_plant', executable='plant_sim', output='screen',
             parameters=[share('pend_plant', 'plant_sim.yaml'), *extra, {'lockstep': lockstep}]),
        Node(package='pend_control', executable=controller, output='screen',
             parameters=[share('pend_control', CONTROLLER_FILES[controller]), *extra],
             remappings=[('pwm_cmd', 'pwm_ctrl'), ('pwm_cmd_stamped', 'pwm_ctrl_stamped')]),
        Node(package='pend_id', executable='identifier', output='screen',
             parameters=[share('pend_id', 'identifier.yaml'), *extra, {'mode': 'on_controller'}]),
    ]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('controller', default_value='lqr', choices=sorted(CONTROLLER_FILES)),
        DeclareLaunchArgument('params_file', default_value='', description='extra YAML for every node'),
        DeclareLaunchArgument('lockstep', default_value='false', choices=['true', 'false']),
        OpaqueFunction(function=_nodes),
    ])
