"""Looking at a running graph: message classes by type name, QoS matching a topic's publishers.

Shared by the recorder and the topic tool.
"""
from __future__ import annotations

import importlib

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def message_class(type_name: str):
    """The generated class of a type name such as 'hexabio_msgs/msg/LegStates'.

    Parameters
    ----------
    type_name : str
        'package/interface/Name'.

    Returns
    -------
    type
        The message class, imported from ``package.interface``.

    Raises
    ------
    LookupError
        The name does not have three parts, or its module or class cannot be imported.
    """
    try:
        package, interface, name = type_name.split('/')
        return getattr(importlib.import_module(f'{package}.{interface}'), name)
    except (ValueError, ImportError, AttributeError) as err:
        raise LookupError(f'cannot import message type {type_name!r}: {err}') from None


def publisher_qos(node: Node, topic: str, depth: int | None) -> QoSProfile | None:
    """A subscription QoS that matches every publisher of ``topic``; None if it has none.

    Reliable unless a publisher is best effort; transient_local when every publisher is (so
    latched data arrives), else volatile.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that reads the graph.
    topic : str
        The topic's full name.
    depth : int or None
        KEEP_LAST this many messages; None: KEEP_ALL.

    Returns
    -------
    rclpy.qos.QoSProfile or None
        The QoS; None when the topic has no publisher.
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
