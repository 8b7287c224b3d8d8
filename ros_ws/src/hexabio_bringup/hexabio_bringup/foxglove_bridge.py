"""Live view in the Foxglove app: the core of the foxglove_bridge node. No rclpy.

What the bridge offers and how, as Foxglove's ROS bridge (foxglove_bridge) offers it, so the
app's default connection (ws://localhost:8765) shows the rig: every topic under the node's
``<namespace>/hexabio/`` prefix, /tf, /tf_static and /diagnostics, each a channel with
message encoding 'cdr' (the ROS message's bytes as they came) and a 'ros2msg' schema, the
type's complete message definition (``ros2msg_definition``). The node
(nodes/foxglove_bridge_node.py) discovers the topics, subscribes to one only while a client
subscribes to its channel (``Demand``) and forwards what arrives.

A complete message definition is the .msg file of the type followed by the .msg file of each
type it uses, recursively, each preceded by a line of 80 '=' and ``MSG: pkg/Type``: byte for
byte what rosbag2's MCAP storage writes into a bag's schema records
(rosbag2_cpp LocalMessageDefinitionSource) and foxglove_bridge advertises. The .msg files are
read from the ament index, ``<prefix>/share/<pkg>/msg/<Type>.msg`` of the first prefix in
AMENT_PREFIX_PATH that has it (the venv's and ros_ws/install's). Why not bag.py's: the trial
bags' schemas are rosbags' ``generate_msgdef``, a text regenerated from its typestore (no
comments, constants rewritten), kept so that bag.py writes rosbags' file byte for byte.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
import os
from pathlib import Path
import re
import threading
from typing import Iterable, Mapping, Sequence

from hexabio_bringup.record.recording import in_namespace, STATUS_TOPIC
from hexabio_core.params import Param, Table
from hexabio_core.streams import NS, TOPICS

# the foxglove_bridge node's parameters
FOXGLOVE_BRIDGE_PARAMS: Table = (
    Param('host', '127.0.0.1', 'address the WebSocket server binds to (0.0.0.0: every '
          'interface; the default keeps it on this machine)'),
    Param('port', 8765, "TCP port of the WebSocket server (8765: the Foxglove app's "
          'default; 0: any free port, see port_file)', range=(0, 65535)),
    Param('port_file', '', 'file to write the bound port to (empty: none); written once the '
          'server listens'),
    Param('discovery_period', 1.0, 'period of looking for new and gone topics (wall clock)',
          's', (0.01, 60.0)),
    Param('take_period', 0.005, 'period of forwarding what has arrived (wall clock)', 's',
          (1e-3, 1.0)),
    Param('message_backlog', 1024, 'messages queued per client; the oldest is dropped when a '
          'slow client lets it fill', range=(16, 1_000_000)),
)

SEPARATOR = '=' * 80
# rosbag2's list, and wstring (rosbag2 would look for a message type 'wstring')
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
# a field's type at the start of a line ('pkg/Type' in 'pkg/Type[] name'): rosbag2's regular
# expression, so a definition names the same dependencies (a bounded string, 'string<=8',
# does not match, nor does a comment)
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_TYPE_NAME = re.compile(r'([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)')
MAX_DEPTH = 50  # nested types, as rosbag2's limit

# What the bridge offers besides the rig's <namespace>/hexabio/ topics: absolute by ROS
# convention (tf2, diagnostic_aggregator)
STANDARD_TOPICS = ('/tf', '/tf_static', '/diagnostics')
# Topics subscribed as their publishers offer them (reliable, transient local when every
# publisher is: latched data arrives, and a transient local subscription would not match a
# volatile publisher): events, faults, the recorder's latched status, /tf_static, the 1 Hz
# diagnostics. Every other one is a stream, subscribed best effort (Stream.qos).
_EVENT_TOPICS = (TOPICS['trial_events'], TOPICS['faults'], STATUS_TOPIC)
STREAM, EVENT = 'stream', 'event'
# A stream's subscription: KEEP_LAST this many samples, taken every take_period (5 ms: 5
# samples of a 1 kHz stream, so none is lost unless the bridge stalls for 10 ms)
STREAM_DEPTH = 10
EVENT_DEPTH = 10


class DefinitionError(LookupError):
    """A message definition cannot be made: a type name not understood or a .msg not found."""


def ament_prefixes(environ: Mapping[str, str] | None = None) -> tuple[Path, ...]:
    """The install prefixes of AMENT_PREFIX_PATH, in lookup order.

    Parameters
    ----------
    environ : mapping of str to str, optional
        The environment to read (default os.environ).

    Returns
    -------
    tuple of Path
        The prefixes (none when the variable is unset or empty).
    """
    text = (os.environ if environ is None else environ).get('AMENT_PREFIX_PATH', '')
    return tuple(Path(p) for p in text.split(os.pathsep) if p)


def split_type_name(type_name: str) -> tuple[str, str]:
    """Split a message type's name into its package and type.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` or ``pkg/Type``.

    Returns
    -------
    tuple of str
        (pkg, Type).

    Raises
    ------
    DefinitionError
        For any other name (a service or an action type among them).
    """
    match = _TYPE_NAME.fullmatch(type_name)
    if match is None:
        raise DefinitionError(f'message type {type_name!r} is not pkg/msg/Type or pkg/Type')
    return match.group(1), match.group(3)


def msg_file(type_name: str, prefixes: Sequence[Path]) -> Path:
    """The .msg file of a message type.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` or ``pkg/Type``.
    prefixes : sequence of Path
        Install prefixes, in lookup order.

    Returns
    -------
    Path
        ``<prefix>/share/<pkg>/msg/<Type>.msg`` of the first prefix that has it.

    Raises
    ------
    DefinitionError
        When the name is not a message type's, or no prefix has its .msg file.
    """
    package, name = split_type_name(type_name)
    for prefix in prefixes:
        path = Path(prefix) / 'share' / package / 'msg' / f'{name}.msg'
        if path.is_file():
            return path
    raise DefinitionError(f'no {package}/msg/{name}.msg in share/{package}/msg of the ament '
                          f'prefixes {", ".join(map(str, prefixes)) or "(none)"}')


def msg_dependencies(text: str, package: str) -> list[str]:
    """The message types a .msg text's fields use.

    Parameters
    ----------
    text : str
        A .msg file's text.
    package : str
        Its package: a bare ``Type`` is of it.

    Returns
    -------
    list of str
        The types as ``pkg/Type``, primitive types left out, sorted (rosbag2's std::set
        order).
    """
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name not in PRIMITIVE_TYPES:
            found.add(name if '/' in name else f'{package}/{name}')
    return sorted(found)


def ros2msg_definition(type_name: str, prefixes: Sequence[Path] | None = None) -> str:
    """The complete message definition of a message type in the 'ros2msg' schema encoding.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (as the ROS graph names it) or ``pkg/Type``.
    prefixes : sequence of Path, optional
        Install prefixes to read ``share/<pkg>/msg/<Type>.msg`` from; default
        AMENT_PREFIX_PATH's.

    Returns
    -------
    str
        The type's .msg text, then for each type it uses (depth first, each level's in
        sorted order, each once) a newline, a line of 80 '=', ``MSG: pkg/Type`` and that
        type's .msg text: rosbag2's and foxglove_bridge's text exactly.
    """
    return _definition(type_name, tuple(ament_prefixes() if prefixes is None else prefixes))


@lru_cache(maxsize=256)
def _definition(type_name: str, prefixes: tuple[Path, ...]) -> str:
    seen: set[tuple[str, str]] = set()

    def text_of(name: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionError(f'{type_name}: types nested more than {MAX_DEPTH} deep')
        package, _ = split_type_name(name)
        text = msg_file(name, prefixes).read_text()
        out = [text]
        for dep in msg_dependencies(text, package):
            key = split_type_name(dep)
            if key not in seen:
                seen.add(key)
                out += ['\n', SEPARATOR, '\nMSG: ', dep, '\n', text_of(dep, depth - 1)]
        return ''.join(out)

    return text_of(type_name, MAX_DEPTH)


# ---- which topics, as which channels -------------------------------------------------------
def offered(topic: str, namespace: str = '/') -> bool:
    """Does the bridge offer ``topic``: under ``<namespace>/hexabio/``, or a standard one."""
    return topic.startswith(in_namespace(NS + '/', namespace)) or topic in STANDARD_TOPICS


def qos_kind(topic: str, namespace: str = '/') -> str:
    """EVENT (subscribe as the publishers offer) or STREAM (best effort, newest samples)."""
    events = {in_namespace(t, namespace) for t in _EVENT_TOPICS} | {'/tf_static',
                                                                    '/diagnostics'}
    return EVENT if topic in events else STREAM


@dataclass(frozen=True)
class ChannelSpec:
    """One channel the bridge advertises: a ROS topic, its type and complete definition.

    Attributes
    ----------
    topic : str
        The ROS topic (absolute).
    type_name : str
        Its type, ``pkg/msg/Type``: the schema's name.
    schema : str
        ros2msg_definition(type_name).
    qos : str
        STREAM or EVENT (qos_kind): how the topic is subscribed.
    """

    topic: str
    type_name: str
    schema: str     # ros2msg_definition(type_name)
    qos: str        # STREAM or EVENT

    @property
    def schema_name(self) -> str:
        """The schema's name: the ROS type name, ``pkg/msg/Type``."""
        return self.type_name


class ChannelTable:
    """The channels to advertise, kept in step with the ROS graph's topics.

    ``update`` takes the topics that have a publisher now and returns what to advertise and
    what to unadvertise; a topic that changed its type is both. A topic the bridge cannot
    offer (several types, no definition) is in ``skipped`` with the reason, until it is gone.

    Parameters
    ----------
    namespace : str
        The node's namespace: the rig's topics are those under ``<namespace>/hexabio/``.
    prefixes : sequence of Path, optional
        Install prefixes the definitions are read from; default AMENT_PREFIX_PATH's.

    Attributes
    ----------
    namespace : str
        As given.
    prefixes : tuple of Path
        The install prefixes.
    channels : dict of str to ChannelSpec
        The advertised channels by topic.
    skipped : dict of str to str
        The topics not offered: why not.
    """

    def __init__(self, namespace: str = '/', prefixes: Sequence[Path] | None = None):
        self.namespace = namespace
        self.prefixes = tuple(ament_prefixes() if prefixes is None else prefixes)
        self.channels: dict[str, ChannelSpec] = {}
        self.skipped: dict[str, str] = {}

    def update(self, topics: Iterable[tuple[str, Sequence[str]]]
               ) -> tuple[list[ChannelSpec], list[ChannelSpec]]:
        """Bring the channels in step with the graph's topics.

        Parameters
        ----------
        topics : iterable of (str, sequence of str)
            (topic, [type names]) of the graph's topics that have a publisher; those the
            bridge does not offer (``offered``) are left out.

        Returns
        -------
        added : list of ChannelSpec
            The channels to advertise.
        removed : list of ChannelSpec
            The channels to unadvertise: gone, or of another type now (then also in
            ``added``, unless the new type cannot be offered).
        """
        present: dict[str, tuple[str, ...]] = {t: tuple(types) for t, types in topics
                                               if offered(t, self.namespace)}
        removed = [spec for topic, spec in self.channels.items()
                   if present.get(topic) != (spec.type_name,)]
        for spec in removed:
            del self.channels[spec.topic]
        self.skipped = {t: why for t, why in self.skipped.items() if t in present}
        added = []
        for topic, types in sorted(present.items()):
            if topic in self.channels or topic in self.skipped:
                continue
            try:
                if len(types) != 1:
                    raise DefinitionError(f'{len(types)} types advertised: {", ".join(types)}')
                spec = ChannelSpec(topic, types[0],
                                   ros2msg_definition(types[0], self.prefixes),
                                   qos_kind(topic, self.namespace))
            except (DefinitionError, OSError, UnicodeDecodeError) as err:
                self.skipped[topic] = str(err)
                continue
            self.channels[topic] = spec
            added.append(spec)
        return added, removed


class Demand:
    """Which channels the clients subscribe to, thread-safe.

    The WebSocket server's threads report subscriptions, the node's executor thread reads
    them.

    Attributes
    ----------
    version : int
        Changes with every subscription or unsubscription, so the node reconciles its ROS
        subscriptions only when something changed.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._subscribers: dict[int, set[int]] = {}  # channel id -> client ids
        self.version = 0

    def subscribe(self, client_id: int, channel_id: int) -> None:
        """A client subscribed to a channel (ids as the WebSocket server gives them)."""
        with self._lock:
            self._subscribers.setdefault(channel_id, set()).add(client_id)
            self.version += 1

    def unsubscribe(self, client_id: int, channel_id: int) -> None:
        """A client unsubscribed from a channel (nothing to forget when it was not on it)."""
        with self._lock:
            clients = self._subscribers.get(channel_id)
            if clients is not None:
                clients.discard(client_id)
                if not clients:
                    del self._subscribers[channel_id]
            self.version += 1

    def wanted(self) -> set[int]:
        """Channel ids with at least one subscribed client."""
        with self._lock:
            return set(self._subscribers)

    def clients(self) -> int:
        """Clients subscribed to at least one channel."""
        with self._lock:
            return len(set().union(*self._subscribers.values()))
