"""A launch_testing test of the graph (run by test/test_launch_testing.py with
``python -m launch_testing.launch_test``): ``workcell.launch.py source:=synthetic`` from the
package's share directory, ReadyToTest; the active test hears joints computed from the
synthetic clouds (nine poses each, one a fused set of the 5 Hz cameras); after the shutdown
launch_testing sends, every process exited with code 0."""

import os
import time
import unittest

import launch
import launch_testing
import launch_testing.actions
import launch_testing.asserts
import launch_testing.markers
import rclpy
from ament_index_python.packages import get_package_share_directory
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource

START_DEADLINE_S = float(os.environ.get("FIVESIX_TEST_START_DEADLINE_S", "400"))
JOINTS = 6


@launch_testing.markers.keep_alive
def generate_test_description():
    share = get_package_share_directory("fivesix_tracking")
    graph = IncludeLaunchDescription(PythonLaunchDescriptionSource(os.path.join(share, "launch", "workcell.launch.py")),
                                     launch_arguments={"source": "synthetic"}.items())
    return launch.LaunchDescription([graph, launch_testing.actions.ReadyToTest()])


class TestGraphOutputs(unittest.TestCase):
    def test_joints_from_synthetic_clouds(self, proc_output):
        from geometry_msgs.msg import PoseArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        ctx = Context()
        rclpy.init(args=[], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = rclpy.create_node("launch_test_probe", context=ctx)
            executor = SingleThreadedExecutor(context=ctx)
            executor.add_node(node)
            got = []
            node.create_subscription(PoseArray, "/fivesix/joints", got.append, 50)
            deadline = time.monotonic() + START_DEADLINE_S
            while len(got) < JOINTS and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
            self.assertGreaterEqual(len(got), JOINTS, "joints did not arrive")
            self.assertTrue(all(len(m.poses) == 9 for m in got))
            stamps = sorted(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got)
            # one output a fused set of the 5 Hz cameras (a loaded machine drops late frames)
            for a, b in zip(stamps, stamps[1:]):
                self.assertGreater(b - a, 0.1)
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)


@launch_testing.post_shutdown_test()
class TestCleanExit(unittest.TestCase):
    def test_every_node_exited_0(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)  # allowable: 0

    def test_seven_nodes_ran(self, proc_info):
        self.assertEqual(len(proc_info.process_names()), 7, proc_info.process_names())
