"""Launch the simulated testbench on a full ROS 2 install: ``ros2 launch rfpt_testbench testbench.launch.py``.

Arguments: ``mode:=lockstep|realtime`` (default realtime), ``spring:=true|false``. Not used by the tests
or the README commands (``launch`` is not installable from PyPI here); ``rfpt-run`` is the tested path.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('rfpt_testbench'), 'config')
    mode = LaunchConfiguration('mode')
    spring = LaunchConfiguration('spring')
    return LaunchDescription([
        DeclareLaunchArgument('mode', default_value='realtime', description='lockstep or realtime'),
        DeclareLaunchArgument('spring', default_value='false', description='spring load of eq 29'),
        Node(package='rfpt_testbench', executable='controller', name='controller', output='screen',
             parameters=[os.path.join(config, 'controller.yaml')]),
        Node(package='rfpt_testbench', executable='sim', name='sim', output='screen',
             parameters=[os.path.join(config, 'sim.yaml'), {'mode': mode, 'spring_enabled': spring}]),
    ])
