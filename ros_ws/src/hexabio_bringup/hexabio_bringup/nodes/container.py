"""A composed graph: every node in one process, spun by one MultiThreadedExecutor.

    python -m hexabio_bringup.nodes.container GRAPH_JSON [ROS ARGUMENTS ...]

GRAPH_JSON (written by hexabio_bringup.graph.Graph) lists NodeSpecs. Each node is built from
its ``module:Class`` with no arguments; its parameters arrive in a params file
(GRAPH_JSON's folder/parameters.yaml, one section per node's fully qualified name: rcl's
``-p NODE:NAME:=VALUE`` matches no node in a namespace), so the Node classes need no changes
to be composed; further ROS arguments (``-r __ns:=/rig2``: graph.namespace_args) apply to
every node. Each node
keeps its own mutually exclusive default callback group: one node's callbacks never run
concurrently, different nodes' do (under one GIL; see graph.py for the trade-off).

Commands on stdin, one a line: ``kill NAME`` destroys that node (fault injection). SIGINT,
SIGTERM or the end of stdin (the launcher is gone) stop the graph: nodes that drain (the
recorder) go last, after taking what has arrived; ``close()`` runs on every node that has it.
"""
from __future__ import annotations

import importlib
import json
from pathlib import Path
import queue
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.signals import SignalHandlerOptions
import yaml

from hexabio_bringup.graph import NodeSpec
from hexabio_bringup.nodes.defaults import ParamsDumper
from hexabio_core.nodes.common import check_parameter_overrides, GIL_SWITCH_INTERVAL


def _node_class(plugin: str):
    module, name = plugin.split(':')
    return getattr(importlib.import_module(module), name)


def _parameters_file(specs: list[NodeSpec], path: Path, ros_args: list[str]) -> Path:
    """Write every node's parameters as a params file; returns its path.

    Its sections are named by the nodes' fully qualified names in the namespace of
    ``ros_args`` (``__ns:=``).
    """
    ns = next((a.split(':=', 1)[1] for a in ros_args if a.startswith('__ns:=')), '/')
    sections = {f'{ns.rstrip("/")}/{s.node_name}': {'ros__parameters': {
        k: str(v) if isinstance(v, Path) else v for k, v in s.parameters.items()}}
        for s in specs if s.parameters}
    path.write_text(yaml.dump(sections or {'/**': {'ros__parameters': {}}}, Dumper=ParamsDumper))
    return path


def _read_commands(commands: queue.Queue) -> None:
    for line in sys.stdin:
        commands.put(line.split())
    commands.put(['stop'])


# The executor's worker threads may still run a callback of a node being removed; give
# them this long to finish before its publishers are destroyed (callbacks take < 1 ms).
_DRAIN_CALLBACKS = 0.2  # s


def _remove(executor, node) -> None:
    executor.remove_node(node)  # no new callbacks of it are started
    time.sleep(_DRAIN_CALLBACKS)
    close = getattr(node, 'close', None)
    if close is not None:
        close()
    node.destroy_node()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    specs = [NodeSpec(**s) for s in json.loads(Path(argv[0]).read_text())]
    params_file = _parameters_file(specs, Path(argv[0]).with_name('parameters.yaml'), argv[1:])
    rclpy.init(args=['container', '--ros-args', *argv[1:], '--params-file', str(params_file)],
               signal_handler_options=SignalHandlerOptions.NO)
    commands: queue.Queue = queue.Queue()
    stop = []  # a plain list: a signal handler must not take the queue's lock
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    threading.Thread(target=_read_commands, args=(commands,), daemon=True).start()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)  # as each node's own process sets it
    executor = MultiThreadedExecutor()
    nodes = {}
    try:
        for spec in specs:
            nodes[spec.node_name] = _node_class(spec.plugin)()
            check_parameter_overrides(nodes[spec.node_name])  # a misspelt one is refused
            executor.add_node(nodes[spec.node_name])
        print(f'composed {", ".join(nodes)}', flush=True)
        while not stop:
            executor.spin_once(timeout_sec=0.1)
            try:
                command = commands.get_nowait()
            except queue.Empty:
                continue
            if command[:1] == ['stop']:
                break
            if command[:1] == ['kill'] and command[1:] and command[1] in nodes:
                _remove(executor, nodes.pop(command[1]))
                print(f'killed {command[1]}', flush=True)
        for name in sorted(nodes, key=lambda n: hasattr(nodes[n], 'drain')):
            node = nodes.pop(name)
            if hasattr(node, 'drain'):
                node.drain()
            _remove(executor, node)
    finally:
        for node in nodes.values():
            _remove(executor, node)
        executor.shutdown()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
