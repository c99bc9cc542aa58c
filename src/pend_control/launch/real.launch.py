"""The real plant: the serial bridge to the Arduino Due and a controller, from their YAML files.

    ros2 launch pend_control real.launch.py port:=/dev/ttyACM0 controller:=cascade_pidf

``params_file``: an extra YAML file (keys ``/**:``) applied after the defaults, to every node.
The same graph without ``launch``: ``pend-graph real --port /dev/ttyACM0 --controller cascade_pidf``.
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
    port = LaunchConfiguration('port').perform(context)
    return [
        Node(package='pend_bridge', executable='serial_bridge', output='screen',
             parameters=[share('pend_control', 'serial_bridge.yaml'), *extra, {'port': port}]),
        Node(package='pend_control', executable=controller, output='screen',
             parameters=[share('pend_control', CONTROLLER_FILES[controller]), *extra]),
    ]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('port', description='serial device of the Arduino Due'),
        DeclareLaunchArgument('controller', default_value='cascade_pidf', choices=sorted(CONTROLLER_FILES)),
        DeclareLaunchArgument('params_file', default_value='', description='extra YAML for every node'),
        OpaqueFunction(function=_nodes),
    ])
