"""Shared fixtures: an isolated ROS domain per test session, localhost discovery only."""
import os

# Set before any rclpy import: every node started by the tests (in process or as child processes)
# uses this domain and never leaves the host. Helpers' and developers' parallel runs differ by pid.
os.environ.setdefault('ROS_DOMAIN_ID', str(200 + os.getpid() % 30))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
