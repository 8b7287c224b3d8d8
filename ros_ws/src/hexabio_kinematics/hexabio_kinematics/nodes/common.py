"""What every hexabio node shares: topic names, QoS, parameter helpers, burst-limited
logging, diagnostics, the executor and the standard main(). Message <-> array conversions
for the 1 kHz streams are in wire.py (raw CDR).

Only node code imports this module (it imports rclpy); cores never do.
"""
from __future__ import annotations

import signal
import sys
import time
from typing import Any, Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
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
    'sim_specimen_wrench_true': f'{NS}/sim/specimen_wrench_true',
    'load_control_status': f'{NS}/load_control/status',
    'preload_solution': f'{NS}/preload/solution',
    'diagnostics': f'{NS}/diagnostics',
    'trial_events': f'{NS}/trial/events',
    'faults': f'{NS}/faults',
    'sim_run_until': f'{NS}/sim/run_until',
    'recorder_progress': f'{NS}/recorder/progress',
    'clock': '/clock',
}
FRAMES = {'base': 'base', 'platform': 'platform', 'load_cell': 'load_cell',
          'specimen_cor': 'specimen_cor'}

# 1 kHz streams: reliable (the recorder must lose nothing on loopback); 1000 samples (1 s)
# of writer history let a reader that stalls catch up instead of losing samples (with 100,
# a 2-core host that starved the recorder for ~0.1-0.2 s while a node was killed lost 9-160
# legs/state samples from the bag). Control loops subscribe with QOS_CONTROL and never see
# this backlog.
QOS_STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE)
# What a control loop subscribes with: the newest sample only (a late loop must not work
# through a backlog of stale states) and best effort, so the reliable publisher keeps no
# acknowledgement state for it (the recorder's reliable subscription still gets all).
QOS_CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
# What a loop subscribes with in lockstep (use_sim_time): every sample, in order. The
# publisher waits for the loop's answer before the next sample, so the queue never grows,
# except for setpoints the trial runner streams ahead of the clock.
# Transient local, as the streams' publishers are in lockstep: a reader that matched late
# (a loaded host) still gets the first samples, so no node waits for ever for one.
QOS_LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
QOS_STREAM_LOCKSTEP = QOS_LOCKSTEP


def stream_qos(lockstep: bool) -> QoSProfile:
    """What a node publishes its streams with: QOS_STREAM, or in lockstep the same kept
    for late-matching readers too."""
    return QOS_STREAM_LOCKSTEP if lockstep else QOS_STREAM
QOS_EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE)


# ---- parameters -----------------------------------------------------------------------
def declare(node: Node, name: str, default: Any, description: str, **constraints) -> Any:
    """Declare a parameter with a descriptor (units in the description) and return it."""
    desc = ParameterDescriptor(description=description, **constraints)
    return node.declare_parameter(name, default, desc).value


def estimator_parameters(node: Node):
    """Declare the sensing-frame estimator's parameters; returns its EstimatorParams.
    Every node that runs the estimator core declares the same ones."""
    from hexabio_kinematics.estimator import EstimatorParams

    d = EstimatorParams()
    accel_t = declare(node, 'accel_std_translation', d.accel_std[0],
                      'Kalman filter white-noise acceleration, m/s^2')
    accel_r = declare(node, 'accel_std_rotation', d.accel_std[1],
                      'Kalman filter white-noise angular acceleration, rad/s^2')
    meas_t = declare(node, 'measurement_std_translation', d.measurement_std[0],
                     'sensing-frame position noise, m')
    meas_r = declare(node, 'measurement_std_rotation', d.measurement_std[1],
                     'sensing-frame orientation noise, rad')
    return EstimatorParams(measurement_std=(meas_t, meas_r), accel_std=(accel_t, accel_r))


def lockstep_enabled(node: Node) -> bool:
    """A node runs in lockstep when it runs on simulation time (use_sim_time): then
    sim_rig steps only when the loop has answered, and a loop takes every sample in order
    and waits for each input its step needs (hexabio_kinematics.lockstep)."""
    return bool(node.get_parameter('use_sim_time').value)


def drop_through(inputs: dict, ns: int) -> None:
    """Lockstep: forget the inputs (stamp ns -> value) stamped at or before ns (used or
    superseded)."""
    for key in [key for key in inputs if key <= ns]:
        del inputs[key]


def step_rate(node: Node, name: str, default, what: str):
    """Declare ``<name>_every`` and ``<name>_delay`` (lockstep.Rate) and return the Rate."""
    from hexabio_kinematics.lockstep import Rate

    every = declare(node, f'{name}_every', default.every,
                    f'lockstep: {what} is made on every Nth state (0: do not wait for it)')
    delay = declare(node, f'{name}_delay', default.delay,
                    f'lockstep: steps after its state that {what} is used from')
    return None if every == 0 else Rate(every, delay)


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
    /hexabio/diagnostics every `period` s of the wall (steady) clock, whichever clock the
    node runs on, with the process's CPU time so far (cpu_time_s); returns the timer."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.clock import Clock, ClockType

    pub = node.create_publisher(DiagnosticArray, TOPICS['diagnostics'], QOS_EVENTS)

    def tick() -> None:
        msg = DiagnosticArray()
        msg.header.stamp = node.get_clock().now().to_msg()
        st = DiagnosticStatus(name=node.get_name(), level=DiagnosticStatus.OK,
                              message=message())
        st.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                     for k, v in {**values(), 'cpu_time_s': time.process_time()}.items()]
        msg.status = [st]
        pub.publish(msg)

    return node.create_timer(period, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))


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


# A thread that wants the GIL waits for the holder to release it, at most this long: the
# default 5 ms would let any busy thread delay a 1 kHz callback by five periods.
GIL_SWITCH_INTERVAL = 1e-4  # s


def make_executor():
    """The executor every hexabio node is spun by: rclpy's EventsExecutor (callbacks
    dispatched from C++), which costs a third of the CPU per message of the Python
    SingleThreadedExecutor (measured: a 1 kHz echo node 11 % of a core vs 23 %)."""
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # an rclpy without it
        from rclpy.executors import SingleThreadedExecutor as EventsExecutor
    return EventsExecutor()


class BackgroundSpin:
    """Spin ``executor`` on a daemon thread until stop(): spin_once with a timeout, so the
    thread ends between callbacks and the executor can then be shut down safely."""

    def __init__(self, executor):
        import threading

        self.executor = executor
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='spin', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and rclpy.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.executor.shutdown()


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
    node = executor = None
    try:
        node = node_factory()
        if want_help:
            _print_help(node, sys.modules[node_factory.__module__].__doc__)
            return 0
        executor = make_executor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
    return 0
