"""What every hexabio node shares, from topic names to the standard main().

Topic names, QoS, parameter helpers, burst-limited logging, diagnostics, the executor and
the standard main(). Message <-> array conversions for the 1 kHz streams are in wire.py
(raw CDR).

Only node code imports this module (it imports rclpy); cores never do.
"""
from __future__ import annotations

import difflib
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from hexabio_core.health import Health, Rule
from hexabio_core.schema import load_yaml, YamlFileError
from hexabio_core.streams import NAMES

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


TAKE_LIMIT = 1000  # messages per subscription per take: a backlog cannot starve the timers


def io_node(node: Node) -> Node:
    """A companion node (``<name>_io``) that no executor spins, for raw subscriptions.

    It is in ``node``'s namespace and context. Its raw subscriptions are read by ``take_raw``
    on the owner's timers, so no Python runs per message (the recorder, the Foxglove bridge,
    the console and rig_view read the 1 kHz streams this way; measured on 2 cores, a
    callback per message for the console's ~5000 msg/s cost ~11 % of a core, taking them on
    a 20 Hz timer ~6 %).
    """
    return rclpy.create_node(f'{node.get_name()}_io', namespace=node.get_namespace(),
                             context=node.context, enable_rosout=False,
                             start_parameter_services=False)


def never_called(*_) -> None:
    """The callback of an ``io_node`` subscription (the node is never spun)."""


def take_raw(subscription, limit: int = TAKE_LIMIT) -> list[tuple[bytes, dict]]:
    """What a raw subscription of an ``io_node`` holds, oldest first, at most ``limit``.

    Returns (CDR bytes, message info with ``received_timestamp`` ns) pairs.
    """
    taken = []
    handle = subscription.handle
    with handle:
        for _ in range(limit):
            got = handle.take_message(subscription.msg_type, True)
            if got is None:
                break
            taken.append(got)
    return taken


def stream_qos(lockstep: bool) -> QoSProfile:
    """The QoS a node publishes its streams with.

    QOS_STREAM, or in lockstep the same kept for late-matching readers too.
    """
    return QOS_STREAM_LOCKSTEP if lockstep else QOS_STREAM
QOS_EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.RELIABLE)


# ---- parameters -----------------------------------------------------------------------
def parameter_value(node: Node, name: str) -> Any:
    """The node's value of a declared parameter; [] for a list declared or given empty.

    An empty list (a table's empty default, declared by its type; ``-p x:=[]``; ``x: []`` in
    a params file) arrives as no value: rcl gives an empty sequence no type, and
    get_parameter raises for it.
    """
    value = node.get_parameter_or(name).value
    return [] if value is None else value


def declare(node: Node, name: str, default: Any, description: str, *, settable: bool = False,
            bounds: tuple[float, float] | None = None, **constraints) -> Any:
    """Declare a parameter with a descriptor (units in the description) and return it.

    Read-only unless ``settable``: only a parameter whose node applies a change (a table's
    settable parameters: hexabio_core.nodes.parameters.declare_table) may be set at run
    time; every other one is read once at start-up, and a set would be accepted and do
    nothing (rclpy refuses a read-only one with a reason).
    ``bounds`` (lo, hi) becomes the descriptor's FloatingPointRange (IntegerRange for an
    int default): rclpy refuses a value outside it, from the command line or a set.
    """
    if bounds is not None:
        lo, hi = bounds
        if isinstance(default, int) and not isinstance(default, bool):
            constraints['integer_range'] = [IntegerRange(from_value=int(lo), to_value=int(hi),
                                                         step=1)]
        else:
            constraints['floating_point_range'] = [FloatingPointRange(
                from_value=float(lo), to_value=float(hi), step=0.0)]
    desc = ParameterDescriptor(description=description, read_only=not settable,
                               **constraints)
    return node.declare_parameter(name, default, desc).value


def lockstep_enabled(node: Node) -> bool:
    """Whether the node runs in lockstep: it does when it runs on simulation time.

    On simulation time (use_sim_time) sim_rig steps only when the loop has answered, and a
    loop takes every sample in order and waits for each input its step needs
    (hexabio_core.lockstep).
    """
    return bool(node.get_parameter('use_sim_time').value)


def drop_through(inputs: dict, ns: int) -> None:
    """Lockstep: forget the inputs (stamp ns -> value) stamped at or before ns.

    They are used or superseded.
    """
    for key in [key for key in inputs if key <= ns]:
        del inputs[key]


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
                        message: Callable[[], str] = lambda: 'ok', period: float = 1.0,
                        rules: Iterable[Rule] = (), hardware_id: str = ''):
    """Publish the node's counters as one DiagnosticStatus on /diagnostics; returns the timer.

    Every `period` s of the wall (steady) clock, whichever clock the node runs on, with the
    process's CPU time so far (cpu_time_s).

    The status is what rqt_robot_monitor and diagnostic_aggregator expect: ``name`` the
    node's fully qualified name without its leading '/' (``sim_rig``, ``rig2/sim_rig``),
    ``hardware_id`` the rig (``rig2/<rig name>`` in a namespace), and the level from
    ``rules`` (hexabio_core.health: OK, WARN, ERROR, STALE over the last period), its
    message what decided it, then the node's own ``message``.
    """
    pub = node.create_publisher(DiagnosticArray, NAMES['diagnostics'], QOS_EVENTS)
    name = node.get_fully_qualified_name().lstrip('/')
    namespace = node.get_namespace().strip('/')
    hardware = f'{namespace}/{hardware_id}' if namespace and hardware_id else hardware_id
    health = Health(rules)

    def tick() -> None:
        counters = {**values(), 'cpu_time_s': time.process_time()}
        level, why = health.assess(counters)
        own = message()
        text = '; '.join(t for t in (why, own if own != 'ok' or not why else '') if t)
        msg = DiagnosticArray()
        msg.header.stamp = node.get_clock().now().to_msg()
        st = DiagnosticStatus(name=name, level=bytes([level]), message=text,
                              hardware_id=hardware)
        st.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                     for k, v in counters.items()]
        msg.status = [st]
        pub.publish(msg)

    return node.create_timer(period, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))


def diagnostics_values(msg, namespace: str = '/') -> dict[str, dict[str, str]]:
    """DiagnosticArray -> {node name: {key: value}} of the statuses of ``namespace``'s nodes.

    Another rig's on the same /diagnostics are left out.
    """
    want = namespace.strip('/')
    out = {}
    for st in msg.status:
        ns, _, name = st.name.rpartition('/')
        if ns == want:
            out[name] = {kv.key: kv.value for kv in st.values}
    return out


# ---- main -----------------------------------------------------------------------------
def _print_help(node: Node, doc: str) -> None:
    exe = sys.argv[0].rsplit('/', 1)[-1]
    print(f'usage: {exe} [--ros-args -p NAME:=VALUE ...]\n')
    print((doc or '').strip() + '\n\nparameters:')
    for name in sorted(node._parameters):
        if name in ('use_sim_time', 'start_type_description_service'):
            continue
        value = parameter_value(node, name)
        value = list(value) if hasattr(value, 'typecode') else value  # an array.array
        d = node.describe_parameters([name])[0]
        more = f' ({d.additional_constraints})' if d.additional_constraints else ''
        settable = '' if d.read_only else '; settable at run time'
        print(f'  {name} (default {value!r}): {d.description}{more}{settable}')


# A thread that wants the GIL waits for the holder to release it, at most this long: the
# default 5 ms would let any busy thread delay a 1 kHz callback by five periods.
GIL_SWITCH_INTERVAL = 1e-4  # s


def make_executor():
    """The executor every hexabio node is spun by: rclpy's EventsExecutor.

    Its callbacks are dispatched from C++, which costs a third of the CPU per message of the
    Python SingleThreadedExecutor (measured: a 1 kHz echo node 11 % of a core vs 23 %).
    """
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    try:  # lazy: the fallback is for an rclpy without it
        from rclpy.experimental import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor as EventsExecutor
    return EventsExecutor()


class BackgroundSpin:
    """Spin ``executor`` on a daemon thread until stop().

    It calls spin_once with a timeout, so the thread ends between callbacks and the executor
    can then be shut down safely.
    """

    def __init__(self, executor):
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


class StartupError(ValueError):
    """A node cannot start as configured (a parameter, a params file); one line."""


# what a node's constructor raises for a bad configuration: a parameter of the wrong type or
# out of its range (rclpy's ParameterException), a value a core refuses (ValueError, pydantic's
# ValidationError among them) or a file that cannot be read
_STARTUP_ERRORS = (ParameterException, ValueError, OSError)


def one_line(err: BaseException) -> str:
    """An exception's text on one line (pydantic and YAML errors span several)."""
    return '; '.join(line.strip() for line in str(err).splitlines() if line.strip())


def params_file_keys(argv: list[str]) -> tuple[set[str], set[str]]:
    """Read every ``--params-file`` of the ROS arguments; returns the parameter names.

    (wildcard, named): the names of the files' wildcard sections (``/**``: meant for
    whichever nodes declare them) and of the sections naming a node (``sim_rig``,
    ``/rig2/sim_rig``, ``/**/sim_rig``). StartupError naming the file when one is not
    readable YAML of ``node: {ros__parameters: {...}}``.
    """
    ros = argv[argv.index('--ros-args') + 1:] if '--ros-args' in argv else []
    paths = [ros[i + 1] for i, a in enumerate(ros[:-1]) if a == '--params-file']
    wildcard, named = set(), set()
    for path in paths:
        try:
            data = load_yaml(path) or {}
        except YamlFileError as err:
            raise StartupError(f'params file {path}: {one_line(err.reason)}') from None
        if not isinstance(data, dict):
            raise StartupError(f'params file {path}: must map node names to '
                               f'ros__parameters, not a {type(data).__name__}')
        for section, body in data.items():
            params = body.get('ros__parameters') if isinstance(body, dict) else None
            if not isinstance(params, dict):
                raise StartupError(f'params file {path}: {section}: needs a '
                                   'ros__parameters mapping')
            node_name = str(section).rstrip('/').rsplit('/', 1)[-1]  # /**/sim_rig: named
            (wildcard if '*' in node_name else named).update(_flat(params))
    return wildcard, named


def _flat(params: dict, prefix: str = '') -> set[str]:
    """Names of a ros__parameters mapping (nested mappings are dotted names)."""
    out = set()
    for key, value in params.items():
        name = f'{prefix}{key}'
        out |= _flat(value, name + '.') if isinstance(value, dict) else {name}
    return out


def check_parameter_overrides(node: Node, wildcard: set[str] = frozenset(),
                              named: set[str] = frozenset()) -> None:
    """Refuse a parameter given to the node that it does not declare (StartupError).

    A parameter given to it (``-p``, or a params file's section for it) must be one it
    declares: a misspelt name would otherwise be ignored silently. Names from a wildcard
    section only are left alone (other nodes may declare them).
    """
    # rclpy keeps the overrides the ROS arguments give this node here (no public accessor)
    given = set(getattr(node, '_parameter_overrides', {}))
    unknown = sorted(given - set(node._parameters) - (set(wildcard) - set(named)))
    if unknown:
        hints = []
        for name in unknown:
            close = difflib.get_close_matches(name, list(node._parameters), n=1)
            hints.append(f'{name!r}' + (f' (did you mean {close[0]!r}?)' if close else ''))
        raise StartupError(f'unknown parameter{"s" if len(unknown) > 1 else ""} '
                           f'{", ".join(hints)}; {node.get_name()} declares '
                           f'{", ".join(sorted(node._parameters))}')


def run(node_factory: Callable[[], Node], args=None) -> int:
    """Standard node main: init, spin, clean shutdown on Ctrl-C (SIGINT) or SIGTERM.

    ``-h``/``--help`` before any ``--ros-args`` prints the node's description and its
    declared parameters (with defaults and units) and exits. Signals only set a flag:
    spinning stops between callbacks, the node's close() stops its own threads, and only
    then is the context shut down (rclpy's own handler shut it down under publishers).
    A configuration the node cannot start with (an unreadable params file, a parameter of
    the wrong type, out of range or unknown, a value its core refuses) is one line on
    stderr, ``<executable>: <what>``, and exit code 2.
    """
    argv = sys.argv if args is None else args
    exe = (argv[0] if argv else 'node').rsplit('/', 1)[-1]
    user_args = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    want_help = any(a in ('-h', '--help') for a in user_args[1:])
    stop = []
    try:
        wildcard, named = params_file_keys(argv)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except (StartupError, RCLError) as err:
        print(f'{exe}: {one_line(err)}', file=sys.stderr)
        return 2
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    node = executor = None
    code = 0
    try:
        try:
            node = node_factory()
            check_parameter_overrides(node, wildcard, named)
        except _STARTUP_ERRORS as err:
            print(f'{exe}: {one_line(err)}', file=sys.stderr)
            code = 2
            return code  # finally: close() and destroy a node built before the check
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
    return code
