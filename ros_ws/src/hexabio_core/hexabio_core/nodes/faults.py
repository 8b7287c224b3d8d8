"""One node's faults topic: hexabio_msgs/Fault with its code as data, stamped and logged.

Every node that reports a fault uses a FaultPublisher (sim_rig, leg_servo, the estimator,
the joint load controller, the trial runner, the console), so a fault is built, stamped
and logged the same way everywhere. The code comes from the core that found the fault
(``HardwareState.fault_code``, ``JointLoadController.abort_code``, ...): nothing sorts
faults by their message text.
"""
from __future__ import annotations

from hexabio_msgs.msg import Fault
from rclpy.node import Node

from hexabio_core.nodes.common import QOS_EVENTS
from hexabio_core.streams import NAMES


class FaultPublisher:
    """Publish a node's faults on ``faults`` (reliable, as every event).

    Parameters
    ----------
    node : rclpy.node.Node
        The node; its name is the faults' ``source`` unless ``source`` is given.
    source : str, optional
        The ``source`` field.
    topic : str, optional
        The topic (default ``hexabio_core.streams.NAMES['faults']``, relative).
    """

    def __init__(self, node: Node, source: str | None = None, topic: str | None = None):
        self._node = node
        self._source = node.get_name() if source is None else source
        self._publisher = node.create_publisher(Fault, NAMES['faults'] if topic is None
                                                else topic, QOS_EVENTS)

    def publish(self, code: int, message: str, *, field: str = '',
                severity: int = Fault.SEVERITY_WARN, stamp: tuple[int, int] | None = None,
                log: bool = False) -> Fault:
        """Publish one fault and return it.

        Parameters
        ----------
        code : int
            One of ``Fault.FAULT_*`` (``hexabio_core.hardware.FAULT_*``).
        message : str
            What happened.
        field : str
            The input field or DOF at fault ('' when none).
        severity : int
            ``Fault.SEVERITY_WARN`` or ``SEVERITY_FAULT`` (the safe hold is engaged).
        stamp : (int, int), optional
            (sec, nanosec) of the sample it concerns; default the node's clock now.
        log : bool
            Also log the message (a warning; an error for SEVERITY_FAULT).
        """
        f = Fault(severity=severity, code=code, source=self._source, field=field,
                  message=message)
        if stamp is None:
            f.header.stamp = self._node.get_clock().now().to_msg()
        else:
            f.header.stamp.sec, f.header.stamp.nanosec = stamp
        self._publisher.publish(f)
        if log:
            logger = self._node.get_logger()
            (logger.error if severity == Fault.SEVERITY_FAULT else logger.warning)(message)
        return f
