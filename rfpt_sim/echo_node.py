"""Echo node for the executor comparison of ``rfpt-bench --only executors`` (joint_states → command).

``python -m rfpt_sim.echo_node single|events|direct`` answers every ``rfpt/bench_ping`` with the same
bytes on ``rfpt/bench_pong``, served by rclpy's SingleThreadedExecutor, the experimental
EventsExecutor, or the DirectSubscription loop the testbench nodes use.
"""
from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from sensor_msgs.msg import JointState

from rfpt_controller.controller_node import LOOP_QOS
from rfpt_controller.fast_loop_node import DirectSubscription


def main(args=None) -> int:
    """Run one echo flavour until interrupted."""
    argv = sys.argv[1:] if args is None else list(args)
    kind = argv[0] if argv else 'single'
    rclpy.init()
    node = rclpy.create_node('bench_echo')
    pub = node.create_publisher(JointState, 'rfpt/bench_pong', LOOP_QOS)
    try:
        if kind == 'direct':
            sub = DirectSubscription(node, JointState, 'rfpt/bench_ping', LOOP_QOS, raw=True)
            while rclpy.ok():
                data = sub.take(0.1)
                if data is not None:
                    pub.publish(data)
        else:
            node.create_subscription(JointState, 'rfpt/bench_ping', pub.publish, LOOP_QOS, raw=True)
            if kind == 'events':
                from rclpy.experimental import EventsExecutor
                executor = EventsExecutor()
            else:
                executor = SingleThreadedExecutor()
            executor.add_node(node)
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
