"""Looking at a running graph: message classes by type name and a subscription QoS that
matches a topic's publishers. Shared by the recorder and the topic tool.
"""
from __future__ import annotations

import importlib

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def message_class(type_name: str):
    """The generated class of a type name such as 'hexabio_msgs/msg/LegStates'."""
    try:
        package, interface, name = type_name.split('/')
        return getattr(importlib.import_module(f'{package}.{interface}'), name)
    except (ValueError, ImportError, AttributeError) as err:
        raise LookupError(f'cannot import message type {type_name!r}: {err}') from None


def publisher_qos(node: Node, topic: str, depth: int | None) -> QoSProfile | None:
    """A subscription QoS that matches every publisher of ``topic``; None if it has none.

    Reliable unless a publisher is best effort; transient_local when every publisher is (so
    latched data arrives), else volatile. KEEP_LAST ``depth``, or KEEP_ALL when None.
    """
    infos = node.get_publishers_info_by_topic(topic)
    if not infos:
        return None
    reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if depth is None else HistoryPolicy.KEEP_LAST,
        depth=depth or 1,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
