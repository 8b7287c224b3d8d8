"""``hexabio topic``: list the ROS graph's topics, print a topic's messages, measure its rate.

    hexabio topic list [-t]
    hexabio topic echo TOPIC [-n N | --once]
    hexabio topic hz TOPIC [--window N] [--duration S]

A stand-in for ``ros2 topic`` (not in the PyPI wheels). echo and hz wait for a publisher,
take the type the topic advertises, import its class ('pkg/msg/Type') and subscribe with a
QoS that matches the publishers (reliable unless one is best effort, transient_local when
all are, so latched data shows). Ctrl-C ends any of them cleanly (hz with its summary).
"""
from __future__ import annotations

import argparse
import array
from collections import deque
import os
import signal
import sys
import time
from typing import Any, Iterator, Sequence

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from hexabio_bringup.introspection import message_class, publisher_qos


# ---- pure helpers -----------------------------------------------------------------------
def _is_message(value: Any) -> bool:
    return hasattr(value, 'get_fields_and_field_types')


def scalar_text(value: Any) -> str:
    """A field value that is not a message as YAML flow text.

    Parameters
    ----------
    value : Any
        The value: a number, bool, str, bytes (a byte/octet field), numpy scalar, or a
        list, tuple, numpy array or array.array of them.

    Returns
    -------
    str
        ``true``/``false``, a string single-quoted (quotes doubled), a sequence as ``[a,
        b]`` (one byte as its number), any other value's repr.
    """
    if isinstance(value, (np.ndarray, array.array)):
        value = value.tolist()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(scalar_text(v) for v in value) + ']'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, bytes):  # a byte/octet field
        return str(value[0]) if len(value) == 1 else scalar_text(list(value))
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return repr(value)


def message_lines(msg: Any, indent: int = 0) -> Iterator[str]:
    """A message as YAML-like lines, ``ros2 topic echo``'s format.

    Parameters
    ----------
    msg : Any
        A generated ROS message.
    indent : int, optional
        Spaces before each of its fields.

    Yields
    ------
    str
        ``name: value`` per field (values as scalar_text); a nested message under
        ``name:``, indented by two spaces more; a sequence of messages as ``- `` items.
    """
    pad = ' ' * indent
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if _is_message(value):
            yield f'{pad}{name}:'
            yield from message_lines(value, indent + 2)
        elif isinstance(value, (list, tuple)) and value and _is_message(value[0]):
            yield f'{pad}{name}:'
            for item in value:
                lines = list(message_lines(item, indent + 2)) or [pad + '  {}']
                yield f'{pad}- {lines[0][indent + 2:]}'
                yield from lines[1:]
        else:
            yield f'{pad}{name}: {scalar_text(value)}'


def rate_stats(times: Sequence[float]) -> dict[str, float] | None:
    """Rate and period statistics of a stream's receive times.

    Parameters
    ----------
    times : sequence of float
        Receive times, s.

    Returns
    -------
    dict of str to float or None
        rate (Hz: 1 / the mean period), min, max and std of the period (s), and window (the
        number of periods); None with fewer than 2 times.
    """
    if len(times) < 2:
        return None
    periods = np.diff(np.asarray(times, dtype=float))
    return {'rate': 1.0 / periods.mean(), 'min': periods.min(), 'max': periods.max(),
            'std': periods.std(), 'window': len(periods)}


def stats_text(stats: dict[str, float]) -> str:
    """One line of rate_stats' statistics, as ``ros2 topic hz`` prints them."""
    return (f'average rate: {stats["rate"]:.3f} Hz  min: {stats["min"]:.6f} s  '
            f'max: {stats["max"]:.6f} s  std dev: {stats["std"]:.6f} s  '
            f'window: {stats["window"]}')


class RateMeter:
    """Receive times of a stream: statistics over the last periods and a summary of all.

    Parameters
    ----------
    window : int
        The number of periods the statistics (report) cover.

    Attributes
    ----------
    times : collections.deque of float
        The last window + 1 receive times, s.
    first, last : float or None
        The first and the last receive time, s (None before any).
    count : int
        Messages received.
    """

    def __init__(self, window: int):
        self.times: deque = deque(maxlen=window + 1)
        self.first = self.last = None
        self.count = 0

    def tick(self, now: float) -> None:
        """Count a message received at ``now``, s."""
        self.times.append(now)
        self.first = now if self.first is None else self.first
        self.last = now
        self.count += 1

    def report(self) -> str:
        """The statistics of the last window as one line (stats_text).

        'no messages yet' until two messages have arrived.
        """
        stats = rate_stats(self.times)
        return stats_text(stats) if stats else 'no messages yet'

    def summary(self) -> str:
        """The whole stream as one line: messages, span (s), overall rate (Hz), last window.

        With fewer than 2 messages (or all at one time), only their number.
        """
        span = self.last - self.first if self.count >= 2 else 0.0
        if span <= 0.0:  # fewer than 2 messages, or all at once: no rate
            return f'summary: {self.count} messages'
        return (f'summary: {self.count} messages in {span:.3f} s, '
                f'{(self.count - 1) / span:.3f} Hz overall; last window: {self.report()}')


# ---- ROS --------------------------------------------------------------------------------
def _wait_for_publisher(node, executor, topic: str, timeout: float, depth: int):
    """(message class, QoS) once ``topic`` has a publisher; None after ``timeout`` s.

    A timeout of 0 waits for ever.
    """
    start, warned = time.monotonic(), False
    while True:
        types = dict(node.get_topic_names_and_types()).get(topic)
        qos = publisher_qos(node, topic, depth) if types else None
        if qos is not None:
            if len(types) > 1:
                print(f'{topic} has several types {types}: using {types[0]}', file=sys.stderr)
            return message_class(types[0]), qos
        waited = time.monotonic() - start
        if timeout and waited > timeout:
            print(f'no publisher on {topic} after {timeout} s', file=sys.stderr)
            return None
        if waited > 1.0 and not warned:
            print(f'waiting for a publisher on {topic}', file=sys.stderr)
            warned = True
        executor.spin_once(timeout_sec=0.05)


def _list(node, executor, args) -> int:
    # A new process finds the others in 0.05-3 s: Fast DDS often learns of an existing
    # participant only from its next periodic announcement (every 3 s), so wait that long.
    end = time.monotonic() + args.spin_time
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    for name, types in sorted(node.get_topic_names_and_types()):
        print(f'{name} [{", ".join(types)}]' if args.show_types else name)
    return 0


def _echo(node, executor, args) -> int:
    found = _wait_for_publisher(node, executor, args.topic, args.timeout, depth=10)
    if found is None:
        return 1
    count = [0]
    limit = 1 if args.once else args.count

    def on_message(msg) -> None:
        if not limit or count[0] < limit:
            print('\n'.join(message_lines(msg)) + '\n---', flush=True)
            count[0] += 1

    node.create_subscription(found[0], args.topic, on_message, found[1])
    while not limit or count[0] < limit:
        executor.spin_once(timeout_sec=0.1)
    return 0


def _hz(node, executor, args) -> int:
    found = _wait_for_publisher(node, executor, args.topic, args.timeout, depth=100)
    if found is None:
        return 1
    meter = RateMeter(args.window)
    # The middleware's reception time, not the callback's: executor delays do not count.
    node.create_subscription(found[0], args.topic,
                             lambda _, info: meter.tick(info['received_timestamp'] * 1e-9),
                             found[1], raw=True)
    start = time.monotonic()
    next_report = start + 1.0
    try:
        while not args.duration or time.monotonic() - start < args.duration:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() >= next_report:
                next_report += 1.0
                print(meter.report(), flush=True)
    except KeyboardInterrupt:
        pass
    print(meter.summary(), flush=True)
    return 0 if meter.count >= 2 else 1


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='hexabio topic', description='List topics, print messages, measure rates.')
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    p = commands.add_parser('list', help='topic names (and types)')
    p.add_argument('-t', '--show-types', action='store_true', help='add each topic\'s types')
    p.add_argument('--spin-time', type=float, default=3.0,
                   help='wait for discovery, s (default %(default)s)')
    for name, help_text in (('echo', 'print messages as YAML'), ('hz', 'measure the rate')):
        p = commands.add_parser(name, help=help_text)
        p.add_argument('topic')
        p.add_argument('--timeout', type=float, default=0.0,
                       help='give up when no publisher appears within this time, s (0: wait)')
    echo, hz = commands.choices['echo'], commands.choices['hz']
    echo.add_argument('-n', '--count', type=int, default=0, help='stop after N messages')
    echo.add_argument('--once', action='store_true', help='stop after one message')
    hz.add_argument('--window', type=int, default=10000, help='periods in the statistics')
    hz.add_argument('--duration', type=float, default=0.0, help='stop after S s (0: Ctrl-C)')
    return parser


def _interrupt(*_) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """``hexabio topic``: list, echo or hz, with a node of its own.

    Parameters
    ----------
    argv : list of str, optional
        The command and its options (default: sys.argv[1:]).

    Returns
    -------
    int
        0 on success, after Ctrl-C or SIGTERM, or when stdout's reader is gone; 1 when echo
        or hz found no publisher within --timeout, the topic's type cannot be imported, or
        hz ended (its duration or Ctrl-C) with fewer than 2 messages.
    """
    args = _parser().parse_args(argv)
    # KeyboardInterrupt between spins for SIGINT and SIGTERM (set even where SIGINT came
    # ignored, as in a background job of a script), not rclpy's context shutdown.
    rclpy.init(args=['hexabio-topic'], signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _interrupt)
    node = rclpy.create_node(f'hexabio_topic_{os.getpid()}', enable_rosout=False,
                             start_parameter_services=False)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        return {'list': _list, 'echo': _echo, 'hz': _hz}[args.command](node, executor, args)
    except KeyboardInterrupt:
        return 0
    except BrokenPipeError:  # piped into head: the reader is gone
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except LookupError as err:  # a topic of a type this installation cannot import
        print(f'hexabio topic: {err}', file=sys.stderr)
        return 1
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
