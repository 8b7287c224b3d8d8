"""recorder: every /hexabio topic (and /rosout when asked) to a rosbag2 MCAP bag.

Every discovery_period s it polls the ROS graph and subscribes to each new matching topic
that has a publisher, with the type that topic advertises and raw CDR (no deserializing):
reliable unless a publisher is best effort, transient_local when all publishers are, and
KEEP_ALL. Every take_period s (wall clock) it takes all that has arrived and writes each
message with its receive time (the middleware's reception timestamp, system clock, ns) or,
on simulation time (use_sim_time, the lockstep graph), with its header stamp (simulation
time; a type without a header gets the node's simulation clock); the trial metadata goes
into the bag's custom_data.

Why poll: the subscriptions belong to a companion node (``<name>_io``) that no executor
spins, so messages wait in the middleware's queue instead of waking the executor one by one.
Measured on 2 cores: 10 k msg/s take ~20 % of a core this way (with no writing) and 100 %
with one executor callback per message, which then loses messages above ~10 k msg/s.
Why KEEP_ALL: with KEEP_LAST 1000 a stall of the recorder longer than 1 s at 1 kHz silently
overwrites messages (measured: a 1.5 s stall lost 500, none reported). KEEP_ALL queues up to
Fast DDS's default 5000 unread messages per topic (5 s at 1 kHz); beyond that the middleware
reports the loss, counted in the status as 'dropped'.

On simulation time it also publishes its progress (/hexabio/recorder/progress, Int64: the
newest stamp, ns, it has written of both legs/state and platform/pose): in lockstep sim_rig
waits when it runs too far ahead, so no publisher's history (1000 samples) overflows
while the recorder is starved.

Ready signal: 'recording' in the log after the first discovery pass, and the latched topic
/hexabio/recorder/status (std_msgs/String, transient_local): JSON with the bag path, the
topics recorded and messages written per topic, the publishers each has matched, the total
and the messages the middleware reported lost (dropped); published once a second and at the
next discovery poll after a topic or a publisher comes or goes. Before publishing, wait
until the status shows your publisher matched (and your publisher's subscription count):
discovery is not symmetric, and what is sent before the recorder knows the publisher is lost.

On SIGINT or SIGTERM it keeps taking until nothing has arrived for 0.2 s (at most 5 s: a
backlog may be queued), then closes the bag; the bag is complete once the process has exited.
Killed (SIGKILL, a crash), it leaves an unfinished bag that lacks at most its open chunk
(chunk_duration of log time, or what was taken since the last lull): ``hexabio bag recover``
completes it.
"""
from __future__ import annotations

import signal
import sys
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from std_msgs.msg import Int64, String

from hexabio_bringup.introspection import message_class, publisher_qos
from hexabio_bringup.record.bag import BagError, BagWriter
from hexabio_bringup.record.recording import (
    check_output,
    GRANT_TOPIC,
    in_namespace,
    PROGRESS_TOPIC,
    PROGRESS_TOPICS,
    RECORDER_PARAMS,
    RecorderConfig,
    status_json,
    STATUS_TOPIC,
)
from hexabio_core.nodes.common import (
    io_node,
    make_executor,
    never_called,
    one_line,
    run,
    take_raw,
)
from hexabio_core.nodes.parameters import declare_table
from hexabio_core.nodes.wire import stamp_ns

STATUS_PERIOD = 1.0  # s
QOS_STATUS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class RecorderNode(Node):
    """The recorder; ``open_bag=False`` only declares the parameters (for --help)."""

    def __init__(self, open_bag: bool = True, **node_kwargs):
        super().__init__('recorder', **node_kwargs)
        config = declare_table(self, RECORDER_PARAMS, RecorderConfig)
        ns = self.get_namespace()  # the rig's topics are in it (common.NAMES are relative)
        own = [in_namespace(t, ns) for t in (STATUS_TOPIC, GRANT_TOPIC, PROGRESS_TOPIC)]
        self._wanted = config.wanted(ns, own)
        self._progress_topics = [in_namespace(t, ns) for t in PROGRESS_TOPICS]
        # topic -> (subscription, message class, message_lost event or None)
        self._recorded: dict[str, tuple] = {}
        self._skipped: dict[str, str] = {}
        self._dropped = 0
        self._last_matched: dict[str, int] = {}
        self._bag = None
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        if not open_bag:
            return
        self._bag = BagWriter(check_output(config.output), config.custom_data(),
                              chunk_duration=config.chunk_duration, fsync=config.chunk_fsync)
        self._io = io_node(self)
        self._status_pub = self.create_publisher(String, own[0], QOS_STATUS)
        self._last_ns: dict[str, int] = {}  # topic -> the newest stamp written (sim time)
        self._progress_pub = self.create_publisher(Int64, own[2], 10) \
            if self._sim_time else None
        self._discover()
        self.get_logger().info(f'recording {len(self._recorded)} topics to '
                               f'{self._bag.path}')
        wall = Clock(clock_type=ClockType.STEADY_TIME)  # simulation time may stand still
        self.create_timer(config.discovery_period, self._discover, clock=wall)
        self.create_timer(config.take_period, self.take, clock=wall)
        self.create_timer(STATUS_PERIOD, self._publish_status, clock=wall)

    @property
    def messages(self) -> int:
        """Messages written so far."""
        return sum(self._bag.counts.values()) if self._bag else 0

    def _discover(self) -> None:
        matched = self._matched()
        changed = matched != self._last_matched
        self._last_matched = matched
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._skipped or not self._wanted(topic):
                continue
            qos = publisher_qos(self, topic, depth=None)  # KEEP_ALL
            if qos is None:
                continue  # no publisher yet: its QoS decides ours, so wait for it
            try:
                if len(types) != 1:
                    raise BagError(f'{len(types)} types advertised: {", ".join(types)}')
                self._subscribe(topic, types[0], qos)
                changed = True
            except (BagError, LookupError) as err:
                self._skipped[topic] = str(err)
                self.get_logger().error(f'not recording {topic}: {err}')
        if changed:
            self._publish_status()

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        cls = message_class(type_name)
        offered = [_bag_qos(i.qos_profile) for i in self.get_publishers_info_by_topic(topic)]
        self._bag.add_topic(topic, type_name, offered)
        subscription = self._io.create_subscription(
            cls, topic, never_called, qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self._recorded[topic] = (subscription, cls, _lost_counter(subscription),
                                 self._sim_time and _stamped(cls))
        self.get_logger().info(f'recording {topic} ({type_name}, '
                               f'{qos.reliability.name.lower()})')

    def take(self) -> int:
        """Write what has arrived (at most common.TAKE_LIMIT per topic); returns how many."""
        taken = 0
        write = self._bag.write_raw
        for topic, (subscription, _cls, _lost, stamped) in self._recorded.items():
            for data, info in take_raw(subscription):
                if stamped:
                    t = stamp_ns(data)
                    self._last_ns[topic] = t
                elif self._sim_time:
                    t = self.get_clock().now().nanoseconds
                else:
                    t = info.get('received_timestamp') or time.time_ns()
                write(topic, t, data)
                taken += 1
        if not taken:  # a lull: what was taken goes to the file now, not after chunk_duration
            self._bag.flush()
        if taken and self._progress_pub is not None:
            followed = [self._last_ns.get(t, -1) for t in self._progress_topics
                        if t in self._recorded]
            if followed:
                self._progress_pub.publish(Int64(data=min(followed)))
        return taken

    def _count_lost(self) -> None:
        lost = 0
        for _sub, _cls, event, _ in self._recorded.values():
            if event is not None:
                with event:
                    lost += event.take_event().total_count
        if lost > self._dropped:
            self.get_logger().error(f'{lost - self._dropped} messages lost ({lost} in all)')
        self._dropped = lost

    def _matched(self) -> dict[str, int]:
        """{topic: publishers its subscription has matched}."""
        return {t: r[0].get_publisher_count() for t, r in self._recorded.items()}

    def _publish_status(self, state: str = 'recording') -> None:
        if not self._bag.closed:
            self._count_lost()
        publishers = {} if self._bag.closed else self._matched()
        self._status_pub.publish(String(data=status_json(
            self._bag.path, self._bag.counts, publishers, self._dropped, self._skipped, state,
            time.process_time())))

    def drain(self, quiet: float = 0.2, limit: float = 5.0) -> None:
        """Take until nothing arrived for ``quiet`` s (at most ``limit`` s)."""
        start = last_taken = time.monotonic()
        while time.monotonic() - last_taken < quiet and time.monotonic() - start < limit:
            if self.take():
                last_taken = time.monotonic()
            else:
                time.sleep(0.01)

    def close(self) -> None:
        """Stop taking messages and finish the bag (idempotent)."""
        if self._bag is None or self._bag.closed:
            return
        self._count_lost()
        for _sub, _cls, event, _ in self._recorded.values():
            if event is not None:
                event.destroy_when_not_in_use()
        self._io.destroy_node()
        self._bag.close()
        self._publish_status('closed')
        self.get_logger().info(f'closed {self._bag.path}: {self.messages} messages on '
                               f'{len(self._recorded)} topics, {self._dropped} lost')


def _stamped(cls) -> bool:
    """Whether the type's CDR leads with a stamp (a std_msgs/Header or a builtin Time)."""
    first = next(iter(cls.get_fields_and_field_types().values()), '')
    return first in ('std_msgs/Header', 'builtin_interfaces/Time')


def _lost_counter(subscription):
    """An rcl event on the subscription's message_lost status, to poll (total_count).

    Not a QoS event callback: an event in a wait set makes rmw_fastrtps wake that wait set
    on every message of the topic (measured: +80 us of CPU per message). rclpy has no public
    way to poll an event; None (losses not counted) where its internal one is missing.
    """
    try:  # lazy: rclpy internals, which another rclpy may lack
        from rclpy.event_handler import QoSSubscriptionEventType
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        with subscription.handle:
            return _rclpy.EventHandle(subscription.handle,
                                      QoSSubscriptionEventType.RCL_SUBSCRIPTION_MESSAGE_LOST)
    except (ImportError, AttributeError, RuntimeError):
        return None


def _bag_qos(q) -> Qos:
    """An rclpy QoSProfile (a publisher's, as discovered) -> rosbags' Qos for the metadata."""
    def t(d) -> QosTime:
        return QosTime(*divmod(d.nanoseconds, 1_000_000_000))

    return Qos(QosHistory(int(q.history)), q.depth, QosReliability(int(q.reliability)),
               QosDurability(int(q.durability)), t(q.deadline), t(q.lifespan),
               QosLiveliness(int(q.liveliness)), t(q.liveliness_lease_duration),
               q.avoid_ros_namespace_conventions)


def main(args=None) -> int:
    """Record until SIGINT/SIGTERM; 2 when a parameter is refused."""
    argv = sys.argv if args is None else args
    user_args = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    if any(a in ('-h', '--help') for a in user_args[1:]):
        return run(lambda: RecorderNode(open_bag=False), args)
    # Our own handlers: rclpy's would shut the context down at once, and what has arrived
    # but not been taken yet would be lost. A plain list: a handler must take no lock.
    stop = []
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(sig))
    node = None
    try:
        node = RecorderNode()
        executor = make_executor()
        executor.add_node(node)
        while not stop:
            executor.spin_once(timeout_sec=0.1)
        node.drain()
    except (ValueError, ParameterException) as err:  # RecorderConfigError, a refused value
        print(f'recorder: {one_line(err)}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
