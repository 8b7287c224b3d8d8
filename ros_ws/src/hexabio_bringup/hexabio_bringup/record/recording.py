"""Recorder core: which topics to record, trial metadata, the output path and the status
report. No rclpy: the recorder node (nodes/recorder_node.py) is the subscription/IO glue.
"""
from __future__ import annotations

import json
from pathlib import Path
import re
from typing import Any, Callable, Iterable

from hexabio_core.streams import TOPICS


def default_topics_regex(namespace: str = '/') -> str:
    """What the recorder records by default: its rig's topics (``<namespace>/hexabio/``, see
    hexabio_core.streams.NAMES) and /diagnostics (every node's status)."""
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


def parse_metadata(text: str) -> dict[str, Any]:
    """The ``metadata`` parameter (a JSON object) -> bag custom_data entries."""
    try:
        value = json.loads(text or '{}')
    except json.JSONDecodeError as err:
        raise RecorderConfigError(f'parameter metadata is not valid JSON: {err}') from None
    if not isinstance(value, dict):
        raise RecorderConfigError('parameter metadata must be a JSON object, not '
                                  f'{type(value).__name__}')
    return value


def check_output(path: str) -> Path:
    """The ``output`` parameter -> the bag directory to create.

    Required; an existing empty directory is accepted (and removed, as the bag writer creates
    the directory itself), anything else that exists is refused: a recording never
    overwrites or appends to one already made.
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
    """A predicate on topic names: matches ``regex`` (re.search), or is /rosout when
    ``record_rosout``, and is not in ``exclude`` (by default the recorder's own status and
    progress and lockstep's step grants)."""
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
    """The status report: bag path, topics (name -> messages written), their number, the
    publishers each subscription has matched (name -> count: wait for yours before
    publishing, or the first messages may arrive before the recorder knows the publisher),
    the total written, messages the middleware reported lost, topics refused (name -> why)."""
    return json.dumps({
        'state': state, 'bag': str(bag), 'topic_count': len(counts),
        'messages': sum(counts.values()), 'dropped': dropped, 'topics': counts,
        'publishers': publishers, 'skipped': skipped, 'cpu_time_s': cpu_time,
    }, sort_keys=True)
