"""foxglove_bridge: the rig's topics live in the Foxglove app (Foxglove SDK WebSocket server).

Serves the Foxglove WebSocket protocol on host:port (default 127.0.0.1:8765, the app's
default connection string ws://localhost:8765; port 0 = any free port, written to
``port_file``). Every discovery_period s (wall clock) it looks at the ROS graph and
advertises each topic under ``<namespace>/hexabio/`` that has a publisher, and /tf,
/tf_static and /diagnostics, as a channel with message encoding 'cdr' and a 'ros2msg' schema
(the type's complete .msg definition, hexabio_bringup.foxglove_bridge); a topic that is gone
is unadvertised. It subscribes to a topic only while a client subscribes to its channel, with
raw CDR: the bytes are forwarded as they came, never deserialized. A message's log time is
its receive time: the middleware's reception timestamp, system clock, ns (the header stamp
is in the message, for the app's plots to use as their x axis).

Cost to the graph: streams are subscribed best effort, KEEP_LAST 10 (a best-effort reader
gets no retransmissions and holds no acknowledgement state in the reliable publisher, so the
bridge can never slow a 1 kHz loop); events, faults, the recorder's status, /tf_static and
/diagnostics as their publishers offer them (reliable; transient local when they are). As
the recorder does, the subscriptions belong to a companion node that no executor spins:
every take_period s the node takes what has arrived, instead of one executor callback per
message.

A slow client: the SDK queues each client's messages (``message_backlog`` of them, set
explicitly below) and drops the oldest when that queue is full; its control queue
(advertisements, status) has the same size and a client that lets that fill is disconnected.
Logging a message only queues it, so a client that never reads costs the bridge its queue
and nothing else, and the graph nothing.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time

import foxglove
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hexabio_bringup.foxglove_bridge import (
    ChannelSpec,
    ChannelTable,
    Demand,
    EVENT,
    EVENT_DEPTH,
    FOXGLOVE_BRIDGE_PARAMS,
    STREAM_DEPTH,
)
from hexabio_bringup.introspection import message_class, publisher_qos
from hexabio_core.health import Rule
from hexabio_core.nodes.common import (
    io_node,
    never_called,
    publish_diagnostics,
    run,
    StartupError,
    take_raw,
)
from hexabio_core.nodes.parameters import declare_table

QOS_STREAM_VIEW = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                             reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)


class _Listener:
    """The WebSocket server's callbacks (its threads): subscriptions into the Demand only.

    Nothing here calls into rclpy or the SDK, so no lock is taken across the two.
    """

    def __init__(self, demand: Demand):
        self.demand = demand

    def on_subscribe(self, client, channel) -> None:
        self.demand.subscribe(client.id, channel.id)

    def on_unsubscribe(self, client, channel) -> None:
        self.demand.unsubscribe(client.id, channel.id)


class FoxgloveBridgeNode(Node):
    """The bridge.

    ``serve=False`` only declares the parameters (for --help and the config files).
    """

    def __init__(self, serve: bool = True):
        super().__init__('foxglove_bridge')
        config = declare_table(self, FOXGLOVE_BRIDGE_PARAMS)
        host, port, self.port_file = config['host'], config['port'], config['port_file']
        self.table = ChannelTable(self.get_namespace())
        self.demand = Demand()
        self.forwarded = 0
        self._channels: dict[str, foxglove.Channel] = {}  # topic -> channel
        self._by_id: dict[int, ChannelSpec] = {}           # channel id -> spec
        self._subscriptions: dict[str, tuple] = {}         # topic -> (subscription, class)
        self._demand_version = -1
        self.server = None
        if not serve:
            return
        self._io = io_node(self)
        self._fox_context = foxglove.Context()  # this bridge's channels only
        # message_backlog_size: the per-client queue above (the SDK's default is 1024 too;
        # set here so that the drop policy is a parameter of ours, not a default of theirs)
        try:
            self.server = foxglove.start_server(
                name=f'hexabio {self.get_fully_qualified_name()}', host=host, port=port,
                server_listener=_Listener(self.demand), context=self._fox_context,
                message_backlog_size=config['message_backlog'])
        except RuntimeError as err:  # the SDK's FoxgloveError: a port taken, a bad host
            self._io.destroy_node()
            raise StartupError(f'cannot serve on {host}:{port}: {err}') from None
        self.port = self.server.port
        if self.port_file:
            _write_atomically(Path(self.port_file), f'{self.port}\n')
        wall = Clock(clock_type=ClockType.STEADY_TIME)  # simulation time may stand still
        self._discover()
        self.create_timer(config['discovery_period'], self._discover, clock=wall)
        self.create_timer(config['take_period'], self.forward, clock=wall)
        publish_diagnostics(self, lambda: {
            'forwarded': self.forwarded, 'clients': self.demand.clients(),
            'channels': len(self._channels), 'subscribed': len(self._subscriptions),
            'skipped': len(self.table.skipped)},
            rules=(Rule('skipped', 'topics not offered (no definition)'),))
        self.get_logger().info(f'Foxglove WebSocket server on ws://{host}:{self.port} '
                               f'(port {self.port}), {len(self._channels)} channels')

    # ---- channels ------------------------------------------------------------------------
    def _discover(self) -> None:
        topics = [(t, types) for t, types in self.get_topic_names_and_types()
                  if self.count_publishers(t) > 0]
        skipped = dict(self.table.skipped)
        added, removed = self.table.update(topics)
        for spec in removed:
            self._unsubscribe(spec.topic)
            channel = self._channels.pop(spec.topic)
            self._by_id.pop(channel.id(), None)
            channel.close()  # unadvertised; the server unsubscribes its clients
            self.get_logger().info(f'unadvertised {spec.topic}')
        for spec in added:
            schema = foxglove.Schema(name=spec.schema_name, encoding='ros2msg',
                                     data=spec.schema.encode())
            channel = foxglove.Channel(spec.topic, schema=schema, message_encoding='cdr',
                                       context=self._fox_context)
            self._channels[spec.topic] = channel
            self._by_id[channel.id()] = spec
            self.get_logger().info(f'advertised {spec.topic} ({spec.type_name})')
        for topic, why in self.table.skipped.items():
            if skipped.get(topic) != why:
                self.get_logger().warning(f'not offering {topic}: {why}')

    # ---- subscriptions -------------------------------------------------------------------
    def _reconcile(self) -> None:
        """Subscribe to the topics some client wants, unsubscribe from the others."""
        version = self.demand.version
        if version == self._demand_version:
            return
        self._demand_version = version
        wanted = {self._by_id[i].topic for i in self.demand.wanted() if i in self._by_id}
        for topic in [t for t in self._subscriptions if t not in wanted]:
            self._unsubscribe(topic)
        for topic in wanted - set(self._subscriptions):
            self._subscribe(self.table.channels[topic])

    def _subscribe(self, spec: ChannelSpec) -> None:
        if spec.qos == EVENT:
            qos = publisher_qos(self, spec.topic, EVENT_DEPTH) or QoSProfile(
                depth=EVENT_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        else:
            qos = QOS_STREAM_VIEW
        try:
            cls = message_class(spec.type_name)
        except LookupError as err:
            self.get_logger().error(f'cannot subscribe to {spec.topic}: {err}')
            return
        subscription = self._io.create_subscription(
            cls, spec.topic, never_called, qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self._subscriptions[spec.topic] = (subscription, cls)
        self.get_logger().info(f'subscribed to {spec.topic} '
                               f'({qos.reliability.name.lower()}, depth {qos.depth})')

    def _unsubscribe(self, topic: str) -> None:
        entry = self._subscriptions.pop(topic, None)
        if entry is not None:
            self._io.destroy_subscription(entry[0])
            self.get_logger().info(f'unsubscribed from {topic}')

    def forward(self) -> int:
        """Send what has arrived to the subscribed clients; returns how many messages."""
        self._reconcile()
        sent = 0
        for topic, (subscription, _cls) in self._subscriptions.items():
            log = self._channels[topic].log
            for data, info in take_raw(subscription):
                log(data, log_time=info.get('received_timestamp') or time.time_ns())
                sent += 1
        self.forwarded += sent
        return sent

    def close(self) -> None:
        """Stop the server and drop the subscriptions (idempotent)."""
        if self.server is None:
            return
        self.server.stop()
        self.server = None
        for channel in self._channels.values():
            channel.close()
        self._channels.clear()
        for topic in list(self._subscriptions):
            self._unsubscribe(topic)
        self._io.destroy_node()
        self.get_logger().info(f'stopped: {self.forwarded} messages forwarded')


def _write_atomically(path: Path, text: str) -> None:
    """Write a file that a reader sees whole or not at all."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.')
    with os.fdopen(fd, 'w') as f:
        f.write(text)
    os.replace(tmp, path)


def main(args=None) -> int:
    """Serve until SIGINT/SIGTERM; 2 when a parameter is refused or the port is taken."""
    argv = sys.argv if args is None else args
    user_args = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    if any(a in ('-h', '--help') for a in user_args[1:]):
        return run(lambda: FoxgloveBridgeNode(serve=False), args)  # no server for --help
    return run(FoxgloveBridgeNode, args)


def hexabio_main(argv: list[str] | None = None) -> int:
    """``hexabio foxglove [--host H] [--port P] [--ros-args ...]``: the bridge, as main()."""
    argv = sys.argv[1:] if argv is None else list(argv)
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    own, ros = argv[:split], argv[split + 1:]
    parser = argparse.ArgumentParser(
        prog='hexabio foxglove', description="Serve the rig's topics to the Foxglove app "
        '(connect it to ws://HOST:PORT; Ctrl-C stops)')
    parser.add_argument('--host', default='127.0.0.1', help='bind address (default %(default)s)')
    parser.add_argument('--port', type=int, default=8765, help='port (default %(default)s)')
    args = parser.parse_args(own)
    return main(['foxglove_bridge', '--ros-args', '-p', f'host:={args.host}',
                 '-p', f'port:={args.port}', *ros])


if __name__ == '__main__':
    sys.exit(main())
