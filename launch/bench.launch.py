"""Launch the bench on a full ROS 2 install: ``ros2 launch rfpt_testbench bench.launch.py port:=/dev/serial/by-id/...``.

The serial bridge and the controller as two nodes of one process (``bridge-controller``: the
serial reader thread steps the controller and writes the command; docs/BENCH.md §4), or with
``separate_controller:=true`` as two processes over DDS. Arguments: ``port`` (required; the
Teensy, or an ``rfpt-emulator --link`` path), ``arm_on_start:=true|false`` (default false: ARM with
``ros2 lifecycle set /bridge activate`` or the ``/bridge/arm`` service), ``namespace:=/b1``,
``cpu_dma_latency_us`` (default 0: the bridge keeps the host's idle CPUs from halting while it runs,
docs/TIMING.md; -1 leaves the system alone).

The one process is started without a node name (a launch ``name`` would rename both of its
nodes); its parameters are the two generated files plus the arguments, each node taking the
names it declares. Not used by the tests (``launch`` is not installable from PyPI here);
``rfpt-run --plant serial --port ...`` is the tested path.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('rfpt_testbench'), 'config')
    port = LaunchConfiguration('port')
    arm = LaunchConfiguration('arm_on_start')
    namespace = LaunchConfiguration('namespace')
    separate = LaunchConfiguration('separate_controller')
    controller_yaml, bridge_yaml = (os.path.join(config, f) for f in ('controller.yaml', 'bridge.yaml'))
    bridge_args = {'port': port, 'arm_on_start': arm, 'cpu_dma_latency_us': LaunchConfiguration('cpu_dma_latency_us')}
    return LaunchDescription([
        DeclareLaunchArgument('port', description='serial port of the Teensy (/dev/serial/by-id/...)'),
        DeclareLaunchArgument('arm_on_start', default_value='false', description='ARM with the first command'),
        DeclareLaunchArgument('namespace', default_value='', description='namespace of the bench, e.g. /b1'),
        DeclareLaunchArgument('cpu_dma_latency_us', default_value='0',
                              description='PM QoS CPU-latency request the bridge holds (-1: none)'),
        DeclareLaunchArgument('separate_controller', default_value='false',
                              description='controller in its own process (commands over DDS)'),
        Node(package='rfpt_testbench', executable='bridge-controller', namespace=namespace, output='screen',
             parameters=[controller_yaml, bridge_yaml, bridge_args], condition=UnlessCondition(separate)),
        Node(package='rfpt_testbench', executable='controller', name='controller', namespace=namespace,
             output='screen', parameters=[controller_yaml], condition=IfCondition(separate)),
        Node(package='rfpt_testbench', executable='bridge', name='bridge', namespace=namespace,
             output='screen', parameters=[bridge_yaml, bridge_args], condition=IfCondition(separate)),
    ])
