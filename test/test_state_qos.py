"""Every controller keeps only the newest state: its ``joint_states`` subscription is sensor-data QoS
(best effort, volatile) with depth 1. With a deeper queue a stalled controller would work through
stale states and answer each with a stale command. The cart-pole's controllers and the helicopter
arm's alike. The nodes are built in the test's process: a subscription's depth is not carried by
DDS discovery, so the graph of running nodes cannot show it."""
import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

pytestmark = pytest.mark.ros


def _classes():
    from pend_control.arm_nodes import ArmPIDNode, ArmStateFeedbackNode
    from pend_control.cascade_node import CascadeNode
    from pend_control.lqr_node import LQRNode
    from pend_control.smc_node import SMCNode
    return [LQRNode, SMCNode, CascadeNode, ArmPIDNode, ArmStateFeedbackNode]


def test_every_controller_subscribes_to_the_newest_state_only(ros_domain):
    rclpy.init()
    try:
        for cls in _classes():
            node = cls()
            try:
                (sub,) = [s for s in node.subscriptions if s.topic_name == '/joint_states']
                q = sub.qos_profile
                assert (q.history, q.depth, q.reliability, q.durability) == (
                    HistoryPolicy.KEEP_LAST, 1, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE), \
                    (node.get_name(), q.history, q.depth, q.reliability, q.durability)
            finally:
                node.destroy_node()
    finally:
        rclpy.shutdown()
