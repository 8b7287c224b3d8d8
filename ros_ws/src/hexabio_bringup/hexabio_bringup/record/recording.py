"""Recorder core: which topics to record, trial metadata, the output path and the status report.

No rclpy: the recorder node (nodes/recorder_node.py) is the subscription/IO glue.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
from pathlib import Path
import re
from typing import Any, Callable, Iterable, Mapping

from hexabio_core.params import check_fields, Param, STR, Table
from hexabio_core.streams import TOPICS


def default_topics_regex(namespace: str = '/') -> str:
    """What the recorder records by default: its rig's topics and /diagnostics.

    Parameters
    ----------
    namespace : str
        The recorder's namespace: its rig's topics are those under ``<namespace>/hexabio/``
        (see hexabio_core.streams.NAMES).

    Returns
    -------
    str
        A regular expression (for re.search) matching those topics and /diagnostics (every
        node's status).
    """
    return f'^{re.escape(namespace.rstrip("/"))}/hexabio/|^/diagnostics$'


DEFAULT_TOPICS_REGEX = default_topics_regex()  # in the root namespace
STATUS_TOPIC = TOPICS['recorder_status']
# lockstep's step grants: flow control of the runner's, as timing-dependent as diagnostics
# are but with nothing to tell afterwards
GRANT_TOPIC = TOPICS['sim_run_until']
# the recorder's own progress (std_msgs/Int64: the newest stamp, ns, it has written of every
# stream in PROGRESS_TOPICS it records): in lockstep sim_rig waits for it
PROGRESS_TOPIC = TOPICS['recorder_progress']
PROGRESS_TOPICS = (TOPICS['legs_state'], TOPICS['platform_pose'])
ROSOUT = '/rosout'


def in_namespace(topic: str, namespace: str) -> str:
    """A root-namespace /hexabio name (above) as a node in ``namespace`` resolves it."""
    return namespace.rstrip('/') + topic


class RecorderConfigError(ValueError):
    """A recorder parameter is refused; the message names the parameter."""


RECORDER_PARAMS: Table = (
    Param('output', '', 'bag directory to create (required; an existing non-empty path is '
          'refused)'),
    Param('metadata', [], 'key=value entries -> bag custom_data (protocol, rig, specimen, '
          'controller, project revision, ...)', list_of=STR),
    Param('topics_regex', '', "record the topics this regular expression matches "
          "(re.search); empty: the rig's (<namespace>/hexabio/) and /diagnostics"),
    Param('record_rosout', False, 'also record /rosout'),
    Param('discovery_period', 0.2, 'graph polling period for new topics', 's', (1e-3, 60.0)),
    Param('take_period', 0.02, 'period of taking what has arrived', 's', (1e-3, 10.0)),
    Param('chunk_duration', 0.1, 'crash safety: a bag chunk closes after this span of log '
          'time and goes to the OS at once', 's', (1e-3, 3600.0)),
    Param('chunk_fsync', False, 'crash safety: also fsync each chunk'),
)


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder node's parameters (SI; RECORDER_PARAMS describes each).

    Attributes
    ----------
    output : str
        The bag directory to create.
    metadata : list of str
        ``key=value`` entries of the bag's custom_data.
    topics_regex : str
        What is recorded ('': the rig's topics, default_topics_regex).
    record_rosout : bool
        Also record /rosout.
    discovery_period, take_period, chunk_duration : float
        Graph polling and taking periods, and a chunk's span of log time, s.
    chunk_fsync : bool
        Also fsync each chunk.

    Raises
    ------
    RecorderConfigError
        Naming the parameter, when a value is not one of its parameter's (a metadata entry
        that is not key=value, a regex that does not compile).
    """

    output: str = ''
    metadata: list[str] = field(default_factory=list)
    topics_regex: str = ''
    record_rosout: bool = False
    discovery_period: float = 0.2
    take_period: float = 0.02
    chunk_duration: float = 0.1
    chunk_fsync: bool = False

    def __post_init__(self):
        try:
            check_fields(self, RECORDER_PARAMS)
        except ValueError as err:
            raise RecorderConfigError(f'parameter {err}') from None
        parse_metadata(self.metadata)
        if self.topics_regex:
            topic_filter(self.topics_regex)

    def custom_data(self) -> dict[str, str]:
        """The metadata as the bag's custom_data."""
        return parse_metadata(self.metadata)

    def wanted(self, namespace: str, own: Iterable[str]) -> Callable[[str], bool]:
        """What a recorder in ``namespace`` records (topic_filter), never ``own`` topics."""
        return topic_filter(self.topics_regex or default_topics_regex(namespace),
                            self.record_rosout, own)


def parse_metadata(entries: Iterable[str]) -> dict[str, str]:
    """The ``metadata`` parameter (``key=value`` strings) -> bag custom_data entries.

    Parameters
    ----------
    entries : iterable of str
        ``key=value`` strings (the value may hold further '=').

    Returns
    -------
    dict of str to str
        {key, stripped of whitespace: value}.

    Raises
    ------
    RecorderConfigError
        Naming the entry, when it has no ``=`` or no key, or repeats a key.
    """
    out: dict[str, str] = {}
    for i, entry in enumerate(entries):
        key, eq, value = entry.partition('=')
        if not eq or not key.strip():
            raise RecorderConfigError(f'metadata[{i}]: must be key=value, not {entry!r}')
        if key.strip() in out:
            raise RecorderConfigError(f'metadata[{i}]: key {key.strip()!r} given twice')
        out[key.strip()] = value
    return out


def metadata_entries(metadata: Mapping[str, Any]) -> list[str]:
    """A metadata dict as the ``metadata`` parameter's ``key=value`` entries.

    Parameters
    ----------
    metadata : mapping of str to Any
        The trial metadata (protocol, rig, specimen, controller, ...).

    Returns
    -------
    list of str
        ``key=value`` per item, a value that is not a str JSON-encoded (as BagWriter stores
        it).
    """
    return [f'{k}={v if isinstance(v, str) else json.dumps(v)}' for k, v in metadata.items()]


def check_output(path: str) -> Path:
    """The ``output`` parameter -> the bag directory to create.

    Required; an existing empty directory is accepted (and removed, as the bag writer creates
    the directory itself), anything else that exists is refused: a recording never
    overwrites or appends to one already made.

    Parameters
    ----------
    path : str
        The ``output`` parameter.

    Returns
    -------
    Path
        The bag directory, which does not exist now.

    Raises
    ------
    RecorderConfigError
        When ``path`` is empty, or names something that exists and is not an empty
        directory.
    """
    if not path:
        raise RecorderConfigError('parameter output (the bag directory) is required')
    out = Path(path)
    if out.is_dir() and not any(out.iterdir()):
        out.rmdir()
    elif out.exists():
        raise RecorderConfigError(f'parameter output: {out} exists and is not empty; '
                                  'refusing to overwrite a recording')
    return out


def topic_filter(regex: str, record_rosout: bool = False,
                 exclude: Iterable[str] = (STATUS_TOPIC, GRANT_TOPIC, PROGRESS_TOPIC)
                 ) -> Callable[[str], bool]:
    """A predicate on topic names: which topics to record.

    A topic is wanted when it matches ``regex`` (re.search), or is /rosout when
    ``record_rosout``, and is not in ``exclude``.

    Parameters
    ----------
    regex : str
        The regular expression.
    record_rosout : bool
        Also want /rosout.
    exclude : iterable of str
        Topics never wanted (by default the recorder's own status and progress and
        lockstep's step grants, in the root namespace).

    Returns
    -------
    callable
        ``wanted(topic) -> bool``.

    Raises
    ------
    RecorderConfigError
        When ``regex`` does not compile.
    """
    try:
        pattern = re.compile(regex)
    except re.error as err:
        raise RecorderConfigError(f'parameter topics_regex {regex!r}: {err}') from None
    excluded = frozenset(exclude)

    def wanted(topic: str) -> bool:
        if topic in excluded:
            return False
        return bool(pattern.search(topic)) or (record_rosout and topic == ROSOUT)

    return wanted


def status_json(bag: Path, counts: dict[str, int], publishers: dict[str, int], dropped: int,
                skipped: dict[str, str], state: str = 'recording',
                cpu_time: float | None = None) -> str:
    """The status report the recorder publishes on STATUS_TOPIC, as JSON.

    Parameters
    ----------
    bag : Path
        The bag directory.
    counts : dict of str to int
        Messages written per topic.
    publishers : dict of str to int
        The publishers each topic's subscription has matched: wait for yours before
        publishing, or the first messages may arrive before the recorder knows the
        publisher.
    dropped : int
        Messages the middleware reported lost.
    skipped : dict of str to str
        Topics refused: why.
    state : str
        'recording', or 'closed' once the bag is finished.
    cpu_time : float or None
        The recorder process's CPU time so far, s.

    Returns
    -------
    str
        A JSON object, keys sorted: 'state', 'bag', 'topics' (counts), 'topic_count' (their
        number), 'messages' (the total written), 'publishers', 'dropped', 'skipped' and
        'cpu_time_s'.
    """
    return json.dumps({
        'state': state, 'bag': str(bag), 'topic_count': len(counts),
        'messages': sum(counts.values()), 'dropped': dropped, 'topics': counts,
        'publishers': publishers, 'skipped': skipped, 'cpu_time_s': cpu_time,
    }, sort_keys=True)
