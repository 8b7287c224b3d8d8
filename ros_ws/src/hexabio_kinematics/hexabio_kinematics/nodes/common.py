"""What every hexabio node shares: topic names, QoS, message <-> array conversions, a
parameter helper, burst-limited logging and the standard main().

Only node code imports this module (it imports rclpy); cores never do.
"""
from __future__ import annotations

import signal
import sys
import time
from typing import Any, Callable

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
import numpy as np
import pinocchio as pin
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rcl_interfaces.msg import ParameterDescriptor

NS = '/hexabio'
TOPICS = {
    'legs_state': f'{NS}/legs/state',
    'legs_command': f'{NS}/legs/command',
    'load_cell_wrench': f'{NS}/load_cell/wrench',
    'platform_pose': f'{NS}/platform/pose',
    'platform_twist': f'{NS}/platform/twist',
    'specimen_pose': f'{NS}/specimen/pose',
    'specimen_wrench': f'{NS}/specimen/wrench',
    'setpoint_pose': f'{NS}/setpoint/pose',
    'setpoint_twist': f'{NS}/setpoint/twist',
    'sim_specimen_pose_true': f'{NS}/sim/specimen_pose_true',
    'diagnostics': f'{NS}/diagnostics',
    'trial_events': f'{NS}/trial/events',
    'faults': f'{NS}/faults',
}
FRAMES = {'base': 'base', 'platform': 'platform', 'load_cell': 'load_cell',
          'specimen_cor': 'specimen_cor'}

# 1 kHz streams: reliable (the recorder must lose nothing on loopback); 100 samples (0.1 s)
# of history let a reader that stalls briefly catch up instead of losing samples.
QOS_STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE)
QOS_EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE)


# ---- time ---------------------------------------------------------------------------
def stamp_to_sec(stamp: Time) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def sec_to_stamp(t: float) -> Time:
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# ---- geometry -----------------------------------------------------------------------
def pose_to_matrix(pose) -> np.ndarray:
    """geometry_msgs/Pose -> 4x4."""
    q = pose.orientation
    T = np.eye(4)
    T[:3, :3] = pin.Quaternion(q.w, q.x, q.y, q.z).normalized().matrix()
    T[:3, 3] = (pose.position.x, pose.position.y, pose.position.z)
    return T


def matrix_to_pose_stamped(T: np.ndarray, stamp: Time, frame_id: str,
                           msg: PoseStamped | None = None) -> PoseStamped:
    msg = PoseStamped() if msg is None else msg
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    p = msg.pose.position
    p.x, p.y, p.z = float(T[0, 3]), float(T[1, 3]), float(T[2, 3])
    q = pin.Quaternion(T[:3, :3])
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = float(q.x), float(q.y), float(q.z), float(q.w)
    return msg


def twist_to_array(twist) -> np.ndarray:
    lin, ang = twist.linear, twist.angular
    return np.array([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z])


def array_to_twist_stamped(v: np.ndarray, stamp: Time, frame_id: str) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    t = msg.twist
    t.linear.x, t.linear.y, t.linear.z = float(v[0]), float(v[1]), float(v[2])
    t.angular.x, t.angular.y, t.angular.z = float(v[3]), float(v[4]), float(v[5])
    return msg


def wrench_to_array(wrench) -> np.ndarray:
    f, m = wrench.force, wrench.torque
    return np.array([f.x, f.y, f.z, m.x, m.y, m.z])


def array_to_wrench_stamped(w: np.ndarray, stamp: Time, frame_id: str) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z = float(w[0]), float(w[1]), float(w[2])
    m.x, m.y, m.z = float(w[3]), float(w[4]), float(w[5])
    return msg


# ---- parameters -----------------------------------------------------------------------
def declare(node: Node, name: str, default: Any, description: str, **constraints) -> Any:
    """Declare a parameter with a descriptor (units in the description) and return it."""
    desc = ParameterDescriptor(description=description, **constraints)
    return node.declare_parameter(name, default, desc).value


# ---- logging ----------------------------------------------------------------------------
class BurstLog:
    """Log the first of a burst of similar problems, then one summary when it ends.

    A burst ends after `quiet` seconds without a new occurrence. Counts every occurrence.
    """

    def __init__(self, logger, quiet: float = 1.0):
        self._logger = logger
        self._quiet = quiet
        self._bursts: dict[str, list] = {}  # key -> [count_in_burst, last_time]
        self.total: dict[str, int] = {}

    def report(self, key: str, message: str) -> bool:
        """Count one occurrence; returns True when it was logged (first of a burst)."""
        now = time.monotonic()
        self.total[key] = self.total.get(key, 0) + 1
        burst = self._bursts.get(key)
        if burst is not None and now - burst[1] <= self._quiet:
            burst[0] += 1
            burst[1] = now
            return False
        if burst is not None and burst[0] > 1:
            self._logger.warning(f'{key}: {burst[0] - 1} more in the previous burst')
        self._bursts[key] = [1, now]
        self._logger.warning(f'{key}: {message}')
        return True

    def flush(self) -> None:
        for key, (count, _) in self._bursts.items():
            if count > 1:
                self._logger.warning(f'{key}: {count - 1} more in the last burst')
        self._bursts.clear()


# ---- diagnostics ----------------------------------------------------------------------
def publish_diagnostics(node: Node, values: Callable[[], dict[str, Any]],
                        message: Callable[[], str] = lambda: 'ok', period: float = 1.0):
    """Publish the node's counters as one DiagnosticStatus (name = node name) on
    /hexabio/diagnostics every `period` s; returns the timer."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    pub = node.create_publisher(DiagnosticArray, TOPICS['diagnostics'], QOS_EVENTS)

    def tick() -> None:
        msg = DiagnosticArray()
        msg.header.stamp = node.get_clock().now().to_msg()
        st = DiagnosticStatus(name=node.get_name(), level=DiagnosticStatus.OK,
                              message=message())
        st.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                     for k, v in values().items()]
        msg.status = [st]
        pub.publish(msg)

    return node.create_timer(period, tick)


def diagnostics_values(msg) -> dict[str, dict[str, str]]:
    """DiagnosticArray -> {status name: {key: value}}."""
    return {st.name: {kv.key: kv.value for kv in st.values} for st in msg.status}


# ---- main -----------------------------------------------------------------------------
def _print_help(node: Node, doc: str) -> None:
    exe = sys.argv[0].rsplit('/', 1)[-1]
    print(f'usage: {exe} [--ros-args -p NAME:=VALUE ...]\n')
    print((doc or '').strip() + '\n\nparameters:')
    for name in sorted(node._parameters):
        if name in ('use_sim_time', 'start_type_description_service'):
            continue
        p = node.get_parameter(name)
        desc = node.describe_parameters([name])[0].description
        print(f'  {name} (default {p.value!r}): {desc}')


def run(node_factory: Callable[[], Node], args=None) -> int:
    """Standard node main: init, spin, clean shutdown on Ctrl-C (SIGINT) or SIGTERM.

    ``-h``/``--help`` before any ``--ros-args`` prints the node's description and its
    declared parameters (with defaults and units) and exits. Signals only set a flag:
    spinning stops between callbacks, the node's close() stops its own threads, and only
    then is the context shut down (rclpy's own handler shut it down under publishers).
    """
    argv = sys.argv if args is None else args
    user_args = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    want_help = any(a in ('-h', '--help') for a in user_args[1:])
    stop = []
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    node = None
    try:
        node = node_factory()
        if want_help:
            _print_help(node, sys.modules[node_factory.__module__].__doc__)
            return 0
        while not stop and rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
