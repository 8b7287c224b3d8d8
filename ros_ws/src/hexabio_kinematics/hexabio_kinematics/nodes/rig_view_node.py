"""rig_view: the rig's frames on /tf and /tf_static and the rig drawn as markers, for RViz.

Subscribes platform/pose (PoseStamped, base), legs/state (LegStates) and load_cell/wrench
(WrenchStamped, load_cell), best effort, depth 1, in both clocks: a viewer never slows the
lockstep rig (no reliable reader for sim_rig's writers to wait on); the readers belong to a
companion node that is never spun (common.io_node), and each timer takes the newest sample
of each (no Python per message). Publishes /tf (tf2_msgs/TFMessage: base ->
platform, stamped with the pose's stamp) at tf_rate, /tf_static (transient local, once at
start: platform -> load_cell, platform -> specimen_cor) and hexabio/rig/markers
(visualization_msgs/MarkerArray, hexabio_kinematics.rig_view) at marker_rate. Frame names
carry frame_prefix, as robot_state_publisher's, for a rig in a namespace.
"""
from __future__ import annotations

import sys

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped, TransformStamped, WrenchStamped
from hexabio_msgs.msg import LegStates
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import ColorRGBA
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from hexabio_core.arrays import pose_to_wire
from hexabio_core.health import ALIVE, Rule
from hexabio_core.nodes.common import (
    BurstLog,
    io_node,
    never_called,
    publish_diagnostics,
    QOS_CONTROL,
    run,
    take_raw,
)
from hexabio_core.nodes.parameters import declare_table
from hexabio_core.nodes.wire import LegStatesView, read_pose, read_spatial, stamp_ns, WireError
from hexabio_core.streams import NAMES
from hexabio_kinematics import default_rig, load_rig
from hexabio_kinematics.rig_view import (
    RIG_VIEW_PARAMS,
    RigState,
    RigView,
    VIEW_PARAMS,
    ViewParams,
)

# tf2_ros's own: /tf reliable, depth 100; /tf_static reliable, transient local, depth 1
QOS_TF = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE)
QOS_TF_STATIC = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
QOS_MARKERS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE)
TF_TOPIC, TF_STATIC_TOPIC = '/tf', '/tf_static'  # absolute, by ROS convention


def _transform_msg(transform, stamp) -> TransformStamped:
    x, y, z, qx, qy, qz, qw = pose_to_wire(transform.T)
    msg = TransformStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = transform.parent
    msg.child_frame_id = transform.child
    t, r = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z = x, y, z
    r.x, r.y, r.z, r.w = qx, qy, qz, qw
    return msg


def _color(rgba) -> ColorRGBA:
    r, g, b, a = (float(c) for c in rgba)
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _marker_msg(p, stamp) -> Marker:
    m = Marker(ns=p.ns, id=p.id, type=p.type, action=Marker.ADD, text=p.text)
    m.header.stamp = stamp
    m.header.frame_id = p.frame
    x, y, z, qx, qy, qz, qw = pose_to_wire(p.pose)
    pos, q = m.pose.position, m.pose.orientation
    pos.x, pos.y, pos.z = x, y, z
    q.x, q.y, q.z, q.w = qx, qy, qz, qw
    m.scale.x, m.scale.y, m.scale.z = (float(s) for s in p.scale)
    m.color = _color(p.rgba)
    m.points = [Point(x=x, y=y, z=z) for x, y, z in p.points.tolist()]
    if p.colors is not None:
        m.colors = [_color(c) for c in p.colors]
    return m


class RigViewNode(Node):

    def __init__(self):
        super().__init__('rig_view')
        node = declare_table(self, RIG_VIEW_PARAMS)
        params = declare_table(self, VIEW_PARAMS, ViewParams)
        tf_rate, marker_rate = node['tf_rate'], node['marker_rate']
        self.rig = load_rig(node['rig_file']) if node['rig_file'] else default_rig()
        self.core = RigView(self.rig, params, node['frame_prefix'])
        self._pose = self._legs = self._wrench = None  # the newest bytes of each stream
        self._tf_pose = None  # the pose bytes last sent on /tf
        self._burst = BurstLog(self.get_logger())
        self.tf_published = self.markers_published = 0

        self.pub_tf = self.create_publisher(TFMessage, TF_TOPIC, QOS_TF)
        self.pub_tf_static = self.create_publisher(TFMessage, TF_STATIC_TOPIC, QOS_TF_STATIC)
        self.pub_markers = self.create_publisher(MarkerArray, NAMES['rig_markers'],
                                                 QOS_MARKERS)
        # on a companion node that is never spun: each timer takes the newest sample
        self._io = io_node(self)
        self._readers = {attr: self._io.create_subscription(cls, NAMES[key], never_called,
                                                            QOS_CONTROL, raw=True)
                         for attr, cls, key in (('_pose', PoseStamped, 'platform_pose'),
                                                ('_legs', LegStates, 'legs_state'),
                                                ('_wrench', WrenchStamped, 'load_cell_wrench'))}
        now = self.get_clock().now().to_msg()
        self.pub_tf_static.publish(TFMessage(transforms=[
            _transform_msg(t, now) for t in self.core.static_transforms()]))
        self.create_timer(1.0 / tf_rate, self._publish_tf)
        self.create_timer(1.0 / marker_rate, self._publish_markers)
        publish_diagnostics(self, lambda: {'tf_published': self.tf_published,
                                           'markers_published': self.markers_published,
                                           'refused': sum(self._burst.total.values())},
                            rules=(Rule('tf_published', 'platform pose sent on /tf', ALIVE),
                                   Rule('refused', 'refused inputs')),
                            hardware_id=self.rig.name)
        self.get_logger().info(f'viewing rig {self.rig.name!r} (frames {self.core.frames})')

    def destroy_node(self) -> None:
        self._io.destroy_node()
        super().destroy_node()

    def _take(self) -> None:
        """The newest bytes of each stream that has a sample since the last take."""
        for attr, subscription in self._readers.items():
            for data, _ in take_raw(subscription, 1):
                setattr(self, attr, data)

    def _read_pose(self):
        """(stamp message, T_base_platform) of the newest pose; ValueError when bad."""
        _, T = read_pose(self._pose)
        sec, nanosec = divmod(stamp_ns(self._pose), 1_000_000_000)  # exact: not via float s
        return Time(sec=sec, nanosec=nanosec), T

    def _publish_tf(self) -> None:
        self._take()
        data = self._pose
        if data is None or data is self._tf_pose:
            return  # nothing new: tf2 listeners interpolate between stamps
        self._tf_pose = data
        try:
            stamp, T = self._read_pose()
            transforms = self.core.dynamic_transforms(T)
        except (WireError, ValueError) as err:
            self._burst.report('platform/pose', str(err))
            return
        self.pub_tf.publish(TFMessage(transforms=[_transform_msg(t, stamp)
                                                  for t in transforms]))
        self.tf_published += 1

    def _publish_markers(self) -> None:
        self._take()
        if self._pose is None or self._legs is None or self._wrench is None:
            return  # not every stream has arrived yet
        try:
            stamp, T = self._read_pose()
            legs = LegStatesView(self._legs)
            _, wrench_load_cell = read_spatial(self._wrench, WrenchStamped)
            primitives = self.core.markers(RigState(
                T_base_platform=T, actuator_length=legs.actuator_length,
                actuator_force=legs.actuator_force, sensing_length=legs.sensing_length,
                redundant_length=legs.redundant_length, redundant_force=legs.redundant_force,
                wrench_load_cell=wrench_load_cell))
        except (WireError, ValueError) as err:
            self._burst.report('markers', str(err))
            return
        self.pub_markers.publish(MarkerArray(markers=[_marker_msg(p, stamp)
                                                      for p in primitives]))
        self.markers_published += 1


def main(args=None) -> int:
    return run(RigViewNode, args)


if __name__ == '__main__':
    sys.exit(main())
