"""The contract's QoS profiles do what their docstrings promise, over DDS: a latched topic
hands its last value to a subscriber that joins later, a lockstep or status topic hands it
nothing old, and the kinds are what each kind of traffic needs."""

from __future__ import annotations

import os

import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from pccl_msgs_py.qos import LATCHED_QOS, LOCKSTEP_QOS, SENSOR_QOS, STATUS_QOS
from pccl_msgs_py.spinning import make_executor, spin_until

pytestmark = pytest.mark.ros

TIMEOUT_S = 15.0
TOPIC = f"qos_test_{os.getpid()}"
"""Its own topic, so a concurrent session that drew the same domain cannot feed it."""
QUIET_S = 1.0
"""How long a subscriber that must get nothing is watched after it matched."""


def test_the_profiles_are_reliable_where_a_step_must_not_be_lost() -> None:
    for profile in (LOCKSTEP_QOS, LATCHED_QOS, STATUS_QOS):
        assert profile.reliability == ReliabilityPolicy.RELIABLE
        assert profile.history == HistoryPolicy.KEEP_LAST
    assert LATCHED_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL and LATCHED_QOS.depth == 1
    assert LOCKSTEP_QOS.durability == DurabilityPolicy.VOLATILE
    assert STATUS_QOS.durability == DurabilityPolicy.VOLATILE
    assert STATUS_QOS.depth > LOCKSTEP_QOS.depth >= 1
    assert SENSOR_QOS.reliability == ReliabilityPolicy.BEST_EFFORT


def _late_joiner(context, qos: QoSProfile, values: list[float]) -> tuple[list[float], bool]:
    """Publish ``values`` before any subscriber exists, then subscribe; what it gets."""
    pub_node = rclpy.create_node("qos_pub", context=context)
    sub_node = rclpy.create_node("qos_sub", context=context)
    executor = make_executor(pub_node, sub_node, context=context)
    pub = pub_node.create_publisher(Float64, TOPIC, qos)
    for v in values:
        pub.publish(Float64(data=v))
    got: list[float] = []
    sub = sub_node.create_subscription(Float64, TOPIC, lambda m: got.append(m.data), qos)
    matched = spin_until(executor, lambda: pub.get_subscription_count() == 1
                         and sub.get_publisher_count() == 1, TIMEOUT_S)
    spin_until(executor, lambda: bool(got), QUIET_S if qos.durability ==
               DurabilityPolicy.VOLATILE else TIMEOUT_S)
    spin_until(executor, lambda: False, 0.2)  # anything more that would come
    executor.shutdown()
    pub_node.destroy_node()
    sub_node.destroy_node()
    return got, matched


def test_a_latched_topic_gives_a_late_subscriber_only_the_last_value(ros_context) -> None:
    got, matched = _late_joiner(ros_context, LATCHED_QOS, [0.15, 0.12, 0.09])
    assert matched and got == [0.09]


@pytest.mark.parametrize("qos", [LOCKSTEP_QOS, STATUS_QOS], ids=["lockstep", "status"])
def test_a_volatile_topic_gives_a_late_subscriber_nothing_old(ros_context,
                                                              qos: QoSProfile) -> None:
    got, matched = _late_joiner(ros_context, qos, [1.0, 2.0])
    assert matched and got == []
