"""Graph launcher: start a set of nodes, wait until the ROS graph shows them, stop them.

The PyPI wheels have no ros2 launch; this is the small part of it the rig needs. Two modes:

- ``processes`` (default): every node is its own process, the colcon-installed executable
  ``<prefix>/lib/<pkg>/<exe> --ros-args -p name:=value ...`` (what ``ros2 run`` starts; the
  prefix comes from the ament index). Each writes stdout and stderr to ``<log_dir>/<name>.log``.
  Each uses its own interpreter, so the graph's Python work spreads over all cores.
- ``composed``: every node in ONE process (nodes/container.py), built from its Node class and
  spun by a MultiThreadedExecutor; output to ``<log_dir>/container.log``. It saves a Python
  interpreter, the imports and a DDS participant per node (~0.35 s and tens of MB each), but
  the nodes share one GIL: all their callbacks and the rig's loop thread together must fit
  in one core, and a callback waits for the GIL (up to the switch interval the nodes set,
  0.1 ms, behind a busy thread) before it runs. Messages between the nodes still
  go through DDS (rclpy has no intra-process transport).

``namespace`` (``hexabio graph --namespace rig2``) starts every node in it: their topic names
are relative (hexabio_core.streams.NAMES), so the rig's topics move to
/rig2/hexabio/..., its clock to /rig2/clock, and a second rig runs beside the first.

Children get their own session, so a terminal's Ctrl-C reaches only the launcher, which then
stops them in order: SIGINT, then SIGTERM, then SIGKILL. A NodeSpec's ``name`` must be the
name the node gives itself (by default the executable's name): readiness is checked by name.
"""
from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field, replace
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time
from typing import Any

from ament_index_python.packages import get_package_prefix, PackageNotFoundError

from hexabio_bringup.record.recording import metadata_entries

PROCESSES, COMPOSED = 'processes', 'composed'


class GraphError(RuntimeError):
    """A graph cannot be started or did not come up."""


_EVERY_NODES_TOPICS = ('/rosout', '/parameter_events')


@dataclass(frozen=True)
class NodeSpec:
    """One node of a graph: its package and executable, parameters and Node class.

    Attributes
    ----------
    package : str
        The ROS package that installs the executable.
    executable : str
        The executable's name (``<prefix>/lib/<package>/<executable>``).
    parameters : dict of str to Any
        ROS parameters, name to value (bool, int, float, str, Path or a list of them).
    plugin : str
        ``module:Class`` of its Node, constructed with no arguments: what composed mode
        builds ('': it cannot be composed).
    name : str
        The name the node gives itself ('': the executable's name); readiness is checked by
        it.
    """

    package: str
    executable: str
    parameters: dict[str, Any] = field(default_factory=dict)
    plugin: str = ''
    name: str = ''

    @property
    def node_name(self) -> str:
        """The node's name: ``name``, or the executable's when it is ''."""
        return self.name or self.executable


# ---- ROS arguments ----------------------------------------------------------------------
def ros_arg_value(value: Any) -> str:
    """A parameter value as the YAML text of ``-p name:=VALUE``.

    Parameters
    ----------
    value : bool, int, float, str, Path, or list or tuple of them
        The value.

    Returns
    -------
    str
        ``true``/``false``, the repr of a number, a string or path single-quoted (quotes
        doubled, so that JSON or digits stay strings), a list as ``[a, b, ...]``.

    Raises
    ------
    GraphError
        A value of any other type.
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (str, Path)):
        return "'" + str(value).replace("'", "''") + "'"
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(ros_arg_value(v) for v in value) + ']'
    raise GraphError(f'cannot pass a {type(value).__name__} as a parameter: {value!r}')


def parameter_args(spec: NodeSpec, node_prefix: bool = False) -> list[str]:
    """The ``-p name:=value`` ROS arguments of a node's parameters.

    Parameters
    ----------
    spec : NodeSpec
        The node.
    node_prefix : bool, optional
        Target the node by name (``-p node:name:=value``), as a process holding several
        nodes needs.

    Returns
    -------
    list of str
        '-p' and 'name:=value' per parameter (values as ros_arg_value).

    Raises
    ------
    GraphError
        A parameter value ros_arg_value cannot pass.
    """
    prefix = f'{spec.node_name}:' if node_prefix else ''
    return [arg for k, v in spec.parameters.items()
            for arg in ('-p', f'{prefix}{k}:={ros_arg_value(v)}')]


def executable_path(spec: NodeSpec) -> Path:
    """The path of a node's executable, ``<prefix>/lib/<package>/<executable>``.

    The prefix comes from the ament index (AMENT_PREFIX_PATH).

    Parameters
    ----------
    spec : NodeSpec
        The node.

    Returns
    -------
    Path
        The executable.

    Raises
    ------
    GraphError
        The package is not in the ament index, or it has no such executable (or it is not
        executable).
    """
    try:
        path = Path(get_package_prefix(spec.package)) / 'lib' / spec.package / spec.executable
    except (PackageNotFoundError, ValueError) as err:
        raise GraphError(f'package {spec.package} not found (is the workspace sourced?): '
                         f'{err}') from None
    if not os.access(path, os.X_OK):
        raise GraphError(f'{spec.package} has no executable {spec.executable} ({path})')
    return path


def full_namespace(namespace: str) -> str:
    """A namespace as an absolute ROS namespace: ``rig2`` or ``/rig2`` -> ``/rig2``.

    Parameters
    ----------
    namespace : str
        The namespace, with or without its leading (and trailing) '/'; '' is the root.

    Returns
    -------
    str
        The absolute namespace, ``/`` for the root.

    Raises
    ------
    GraphError
        A part that is not letters, digits and '_' or starts with a digit, or an empty part
        (``a//b``).
    """
    parts = [p for p in namespace.strip().strip('/').split('/') if p] if namespace else []
    bad = [p for p in parts if not re.fullmatch(r'[A-Za-z_][A-Za-z0-9_]*', p)]
    if bad or '//' in namespace.strip().strip('/'):
        raise GraphError(f'namespace {namespace!r}: each part must be letters, digits and '
                         "'_', not starting with a digit")
    return '/' + '/'.join(parts)


def namespace_remaps(namespace: str) -> list[tuple[str, str]]:
    """The remappings every node of a namespaced graph needs.

    rclpy's time source subscribes the absolute /clock, which must be this rig's (sim_rig
    publishes its relative ``clock``).

    Parameters
    ----------
    namespace : str
        The graph's namespace (as full_namespace takes it).

    Returns
    -------
    list of tuple of (str, str)
        (from, to) remappings: [('/clock', '/NS/clock')]; [] for the root.

    Raises
    ------
    GraphError
        An invalid namespace (full_namespace).
    """
    ns = full_namespace(namespace)
    return [] if ns == '/' else [('/clock', f'{ns}/clock')]


def namespace_args(namespace: str) -> list[str]:
    """``-r __ns:=NS`` and namespace_remaps as ROS arguments.

    Parameters
    ----------
    namespace : str
        The graph's namespace (as full_namespace takes it).

    Returns
    -------
    list of str
        The '-r' arguments; [] for the root.

    Raises
    ------
    GraphError
        An invalid namespace (full_namespace).
    """
    ns = full_namespace(namespace)
    if ns == '/':
        return []
    return ['-r', f'__ns:={ns}', *[a for f, t in namespace_remaps(ns)
                                   for a in ('-r', f'{f}:={t}')]]


# ---- the graph --------------------------------------------------------------------------
class Graph:
    """A set of nodes started as processes or composed in one, watched and stopped.

    A context manager: entering starts the graph (it does not wait: see wait_ready), leaving
    stops it.

    Parameters
    ----------
    specs : list of NodeSpec
        The nodes; their node names must be unique.
    log_dir : str or Path
        Where the logs go: ``<name>.log`` per process (``container.log`` when composed) and,
        when composed, the container's graph.json.
    mode : str, optional
        PROCESSES ('processes': one process per node) or COMPOSED ('composed': every node
        in one process).
    namespace : str, optional
        Every node's namespace ('' = the root).

    Attributes
    ----------
    specs : list of NodeSpec
        The nodes.
    mode : str
        PROCESSES or COMPOSED.
    log_dir : Path
        The logs' directory.
    namespace : str
        The absolute namespace (full_namespace).

    Raises
    ------
    GraphError
        An unknown mode, an invalid namespace or two nodes of one name.
    """

    def __init__(self, specs: list[NodeSpec], log_dir: str | Path, mode: str = PROCESSES,
                 namespace: str = ''):
        if mode not in (PROCESSES, COMPOSED):
            raise GraphError(f'mode must be {PROCESSES} or {COMPOSED}, not {mode!r}')
        self.namespace = full_namespace(namespace)
        names = [s.node_name for s in specs]
        if len(set(names)) != len(names):
            raise GraphError(f'node names must be unique: {names}')
        self.specs, self.mode = list(specs), mode
        self.log_dir = Path(log_dir)
        self._procs: dict[str, subprocess.Popen] = {}  # log name -> process
        self._killed: set[str] = set()
        self._probe = None

    @property
    def names(self) -> list[str]:
        """The nodes' names, in the order of specs."""
        return [s.node_name for s in self.specs]

    def commands(self) -> dict[str, list]:
        """The command lines of the processes start() runs.

        Composed, this writes the container's graph.json (the specs) into log_dir, which
        must exist.

        Returns
        -------
        dict of str to list
            Log name (the node's; 'container' when composed) to its command line (str and
            Path items).

        Raises
        ------
        GraphError
            Processes: a node's executable is not found (executable_path) or a parameter
            cannot be passed; composed: a node has no plugin.
        """
        if self.mode == PROCESSES:
            return {s.node_name: [executable_path(s), '--ros-args',
                                  *namespace_args(self.namespace), *parameter_args(s)]
                    for s in self.specs}
        missing = [s.node_name for s in self.specs if not s.plugin]
        if missing:
            raise GraphError(f'composed mode needs module:Class (plugin) for {missing}')
        graph_file = self.log_dir / 'graph.json'
        graph_file.write_text(json.dumps([asdict(s) for s in self.specs], indent=1))
        return {'container': [sys.executable, '-m', 'hexabio_bringup.nodes.container',
                              graph_file, *namespace_args(self.namespace)]}

    def start(self) -> None:
        """Start every node's process, each in a session of its own; it does not wait.

        See wait_ready. Each process writes stdout and stderr to ``log_dir/<name>.log``;
        composed, the container reads its commands (``kill NAME``) from a pipe.

        Raises
        ------
        GraphError
            The graph is already started, or a command cannot be made (commands).
        """
        if self._procs:
            raise GraphError('graph already started')
        self.log_dir.mkdir(parents=True, exist_ok=True)
        for name, command in self.commands().items():
            with open(self.log_dir / f'{name}.log', 'w') as log:
                self._procs[name] = subprocess.Popen(
                    [str(c) for c in command], stdout=log, stderr=subprocess.STDOUT,
                    stdin=subprocess.PIPE if self.mode == COMPOSED else subprocess.DEVNULL,
                    start_new_session=True, text=True)

    def _process(self, name: str) -> subprocess.Popen | None:
        return self._procs.get('container' if self.mode == COMPOSED else name)

    def alive(self) -> dict[str, bool]:
        """Which nodes are running.

        Returns
        -------
        dict of str to bool
            Node name to running: its process started and not exited, and the node not
            killed (in a composed graph a killed node's container still runs).
        """
        return {n: n not in self._killed and self._process(n) is not None
                and self._process(n).poll() is None for n in self.names}

    def wait_ready(self, timeout: float = 30.0, settle: float = 0.5) -> None:
        """Wait until every node is up in the ROS graph and has stayed up ``settle`` s.

        Up: in the ROS graph (by name, in the graph's namespace) with a topic of its own (a
        publisher or subscription besides the /rosout and /parameter_events every rclpy node
        gets at once: its constructor got that far), and every process alive. The settle
        time is there because a node that fails in its constructor is visible for a moment,
        and on a starved host its process can take longer than that to exit (measured in
        CI). Polls every 50 ms.

        Parameters
        ----------
        timeout : float, optional
            The longest wait, s.
        settle : float, optional
            How long every node must have been up, s.

        Raises
        ------
        GraphError
            A node's process ended first, or the nodes were not up after ``timeout`` s;
            with the tail of that node's log.
        """
        deadline = time.monotonic() + timeout
        visible_since = None
        while True:
            dead = [n for n, ok in self.alive().items() if not ok]
            if dead:
                raise GraphError(f'{", ".join(dead)} exited before the graph was ready:\n'
                                 + self._log_tail(dead[0]))
            visible = self.visible_nodes()
            missing = [n for n in self.names if n not in visible or not self._has_topics(n)]
            if missing:
                visible_since = None
            elif visible_since is None:
                visible_since = time.monotonic()
            elif time.monotonic() - visible_since >= settle:
                return
            if time.monotonic() > deadline:
                raise GraphError(f'not in the ROS graph after {timeout} s: {missing}\n'
                                 + self._log_tail((missing or self.names)[0]))
            time.sleep(0.05)

    def _has_topics(self, name: str) -> bool:
        probe = self._probe_node()
        try:
            ns = self.namespace
            topics = ([t for t, _ in probe.get_publisher_names_and_types_by_node(name, ns)]
                      + [t for t, _ in probe.get_subscriber_names_and_types_by_node(name, ns)])
        except Exception:  # e.g. NodeNameNonExistentError: it left the graph meanwhile
            return False
        return any(t not in _EVERY_NODES_TOPICS for t in topics)

    def visible_nodes(self) -> set[str]:
        """Names of the nodes in the graph's namespace that the ROS graph shows now.

        A process that died without cleaning up stays visible until its DDS lease expires
        (Fast DDS: 20 s). The graph is read by a probe node of the launcher's own.

        Returns
        -------
        set of str
            The nodes' names (any node in the namespace, not only the graph's).
        """
        probe = self._probe_node()
        return {name for name, ns in probe.get_node_names_and_namespaces()
                if ns == self.namespace}

    def kill(self, name: str) -> None:
        """Fault injection: kill one node, as in a crash.

        Processes: SIGKILL its process (no clean-up) and reap it; composed: the container
        destroys that node (``kill NAME`` on its stdin). The node is not running afterwards
        (alive).

        Parameters
        ----------
        name : str
            The node's name.

        Raises
        ------
        GraphError
            No node of that name in the graph.
        """
        if name not in self.names:
            raise GraphError(f'no node {name!r} in the graph: {self.names}')
        process = self._process(name)
        if self.mode == COMPOSED:
            process.stdin.write(f'kill {name}\n')
            process.stdin.flush()
        else:
            process.kill()
            process.wait()
        self._killed.add(name)

    def stop(self, timeout: float = 10.0) -> dict[str, int | None]:
        """Stop every process: SIGINT, then SIGTERM, then SIGKILL.

        SIGINT every process and wait up to ``timeout`` s, then SIGTERM and SIGKILL what is
        left (waiting 2 s after each); then close the probe node.

        Parameters
        ----------
        timeout : float, optional
            How long the processes have to exit after SIGINT, s.

        Returns
        -------
        dict of str to int or None
            Node name to its process's exit code (negative: the signal that ended it; None:
            still running after SIGKILL's wait); None for a node that was never started or
            was killed in a composed graph (it had no process of its own).
        """
        procs = list(self._procs.values())
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 2.0)):
            running = [p for p in procs if p.poll() is None]
            for p in running:
                p.send_signal(sig)
            deadline = time.monotonic() + wait
            for p in running:
                try:
                    p.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        for p in procs:
            if p.stdin:
                p.stdin.close()
        self._close_probe()
        codes = {}
        for n in self.names:
            p = self._process(n)
            killed_inside = self.mode == COMPOSED and n in self._killed
            codes[n] = None if p is None or killed_inside else p.returncode
        return codes

    def _log_tail(self, name: str, lines: int = 20) -> str:
        log = self.log_dir / f'{"container" if self.mode == COMPOSED else name}.log'
        text = log.read_text(errors='replace').splitlines() if log.is_file() else []
        return '\n'.join(text[-lines:])

    def _probe_node(self):
        """A node of our own, in a context of its own, to read the ROS graph."""
        if self._probe is None:
            # rclpy (~0.1 s): on use, the trial CLI imports this module without a ROS graph
            import rclpy
            from rclpy.context import Context
            from rclpy.signals import SignalHandlerOptions
            context = Context()
            rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
            self._probe = rclpy.create_node(f'hexabio_graph_probe_{os.getpid()}',
                                            context=context, enable_rosout=False,
                                            start_parameter_services=False)
        return self._probe

    def _close_probe(self) -> None:
        if self._probe is not None:
            context = self._probe.context
            self._probe.destroy_node()
            context.try_shutdown()
            self._probe = None

    def __enter__(self) -> 'Graph':
        self.start()
        return self

    def __exit__(self, *exc) -> bool:
        self.stop()
        return False


# ---- the rig's graph --------------------------------------------------------------------
def default_specs(rig_file: str = '', sim_params_file: str = '', specimen_file: str = '',
                  controller: str = '', record_to: str | Path = '',
                  metadata: dict[str, Any] | None = None,
                  active_preload: bool = False, clock: str = 'lockstep',
                  view: bool = False, foxglove: bool = False) -> list[NodeSpec]:
    """The rig graph's nodes.

    The recorder (first, when ``record_to`` names a bag directory), sim_rig,
    sensing_frame_estimator, leg_servo, and with ``active_preload`` the preload_optimiser
    (leg_servo then force-controls the redundant leg), with ``view`` rig_view (/tf and the
    rig's markers, for RViz), with ``foxglove`` the Foxglove bridge on its default
    ws://127.0.0.1:8765. Empty arguments leave the nodes' defaults.

    Parameters
    ----------
    rig_file, sim_params_file, specimen_file : str, optional
        YAML files of the rig (sim_rig, the estimator, leg_servo, the preload optimiser,
        rig_view), the simulation parameters and the specimen (sim_rig).
    controller : str, optional
        leg_servo's controller.
    record_to : str or Path, optional
        The bag directory the recorder writes ('': no recorder).
    metadata : dict, optional
        The recorder's metadata (JSON-serialisable): the bag's custom_data, passed as
        key=value entries (record.recording.metadata_entries).
    active_preload : bool, optional
        Run the preload optimiser and let leg_servo force-control the redundant leg.
    clock : str, optional
        'lockstep': sim_rig steps when the loop has answered and every node runs on
        simulation time (use_sim_time); 'realtime': the wall clock.
    view : bool, optional
        Also rig_view.
    foxglove : bool, optional
        Also the Foxglove bridge.

    Returns
    -------
    list of NodeSpec
        The nodes, with the clock's parameters (with_clock).

    Raises
    ------
    GraphError
        A clock other than 'lockstep' or 'realtime'.
    """
    if clock not in ('lockstep', 'realtime'):
        raise GraphError(f"clock must be 'lockstep' or 'realtime', not {clock!r}")
    def given(**values):
        return {k: str(v) for k, v in values.items() if v}

    rig = given(rig_file=rig_file)
    specs = [
        NodeSpec('hexabio_sim', 'sim_rig',
                 given(rig_file=rig_file, sim_params_file=sim_params_file,
                       specimen_file=specimen_file),
                 'hexabio_sim.nodes.sim_rig_node:SimRigNode'),
        NodeSpec('hexabio_kinematics', 'sensing_frame_estimator', rig,
                 'hexabio_kinematics.nodes.sensing_frame_estimator_node:'
                 'SensingFrameEstimatorNode'),
        NodeSpec('hexabio_control', 'leg_servo',
                 {**rig, **given(controller=controller),
                  **({'active_preload': True} if active_preload else {})},
                 'hexabio_control.nodes.leg_servo_node:LegServoNode'),
    ]
    if active_preload:
        specs.append(NodeSpec('hexabio_preload', 'preload_optimiser', rig,
                              'hexabio_preload.nodes.preload_optimiser_node:'
                              'PreloadOptimiserNode'))
    if view:
        specs.append(NodeSpec('hexabio_kinematics', 'rig_view', rig,
                              'hexabio_kinematics.nodes.rig_view_node:RigViewNode'))
    if foxglove:
        specs.append(NodeSpec('hexabio_bringup', 'foxglove_bridge', {},
                              'hexabio_bringup.nodes.foxglove_bridge_node:FoxgloveBridgeNode'))
    if record_to:  # first, so that it is subscribed as early as possible
        specs.insert(0, NodeSpec('hexabio_bringup', 'recorder',
                                 {'output': str(record_to),
                                  'metadata': metadata_entries(metadata or {})},
                                 'hexabio_bringup.nodes.recorder_node:RecorderNode'))
    return with_clock(specs, clock)


def with_clock(specs: list[NodeSpec], clock: str) -> list[NodeSpec]:
    """Nodes with a clock's parameters: sim_rig's clock, and use_sim_time in lockstep.

    Parameters
    ----------
    specs : list of NodeSpec
        The nodes.
    clock : str
        'lockstep' (use_sim_time true on every node) or 'realtime'; sim_rig's ``clock``
        parameter.

    Returns
    -------
    list of NodeSpec
        Copies of the specs with those parameters added.
    """
    sim_time = {'use_sim_time': True} if clock == 'lockstep' else {}
    return [replace(s, parameters={**s.parameters, **sim_time,
                                   **({'clock': clock} if s.executable == 'sim_rig' else {})})
            for s in specs]


def _interrupt(*_) -> None:
    raise KeyboardInterrupt


def add_viewer_options(parser: argparse.ArgumentParser, mode: str = '') -> None:
    """Add the --view and --foxglove options (default_specs' view and foxglove) to a parser.

    For hexabio graph and for the trial commands' graph mode.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser.
    mode : str, optional
        A prefix of the options' help (the trial commands: 'graph mode: ').
    """
    parser.add_argument('--view', action='store_true',
                        help=f'{mode}also rig_view: /tf, /tf_static and the rig as markers '
                             '(hexabio/rig/markers) for RViz and Foxglove')
    parser.add_argument('--foxglove', action='store_true',
                        help=f'{mode}also foxglove_bridge: the topics to the Foxglove app on '
                             'ws://localhost:8765')


def graph_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    """Parse ``hexabio graph``'s options (also what rig.launch.py's launch arguments become).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: sys.argv[1:]).

    Returns
    -------
    argparse.Namespace
        The options; ``metadata`` parsed into a dict.

    Raises
    ------
    SystemExit
        Bad options, or --metadata not a JSON object (argparse's usage error, exit code 2);
        --help.
    """
    parser = argparse.ArgumentParser(prog='hexabio graph', description='Run the rig graph '
                                     '(sim_rig, estimator, leg_servo, recorder) until Ctrl-C.')
    parser.add_argument('--composed', action='store_true',
                        help='all nodes in one process (one GIL) instead of one each')
    parser.add_argument('--controller', default='', help='leg_servo controller')
    parser.add_argument('--clock', choices=('realtime', 'lockstep'), default='realtime',
                        help='realtime (default: a live rig to send setpoints to by hand) or '
                             'lockstep (simulation time: sim_rig steps only as far as '
                             'sim/run_until grants, as hexabio trial does)')
    parser.add_argument('--rig', default='', help='rig YAML file (default: the default rig)')
    parser.add_argument('--sim-params', default='', help='simulation parameters YAML file')
    parser.add_argument('--specimen', default='', help='specimen YAML file')
    parser.add_argument('--record', default='', metavar='DIR', help='record a bag to DIR')
    add_viewer_options(parser)
    parser.add_argument('--metadata', default='{}', help='JSON object -> bag custom_data')
    parser.add_argument('--namespace', default='',
                        help='run the rig in this ROS namespace (its topics under '
                             '/NAMESPACE/hexabio, its clock /NAMESPACE/clock), e.g. beside '
                             'another rig on the same network')
    parser.add_argument('--log-dir', default='out/graph', help='node logs (default %(default)s)')
    parser.add_argument('--ready-timeout', type=float, default=30.0, help='s')
    args = parser.parse_args(argv)
    try:
        extra = json.loads(args.metadata)
        assert isinstance(extra, dict)
    except (json.JSONDecodeError, AssertionError):
        parser.error('--metadata must be a JSON object')
    args.metadata = extra
    return args


def graph_specs(args: argparse.Namespace) -> list[NodeSpec]:
    """The nodes ``hexabio graph`` runs with its options; rig.launch.py launches the same.

    Parameters
    ----------
    args : argparse.Namespace
        graph_arguments' options.

    Returns
    -------
    list of NodeSpec
        default_specs of the options; the recorder's metadata is the given files and
        controller (those not empty) updated with --metadata.
    """
    metadata = {**{k: v for k, v in (('rig_file', args.rig), ('controller', args.controller),
                                     ('sim_params_file', args.sim_params),
                                     ('specimen_file', args.specimen)) if v}, **args.metadata}
    return default_specs(args.rig, args.sim_params, args.specimen, args.controller,
                         args.record, metadata, clock=args.clock, view=args.view,
                         foxglove=args.foxglove)


def main(argv: list[str] | None = None) -> int:
    """``hexabio graph``: run the rig graph until Ctrl-C (or SIGTERM).

    Starts the graph, waits until it is ready, reports every node that exits, then stops
    it.

    Parameters
    ----------
    argv : list of str, optional
        The options (graph_arguments; default: sys.argv[1:]).

    Returns
    -------
    int
        0 after Ctrl-C or SIGTERM with every process ending with 0; 1 when every node
        exited, the graph did not come up or a process ended otherwise; 2 when the graph
        cannot be made (GraphError of its arguments).
    """
    args = graph_arguments(argv)
    specs = graph_specs(args)
    for sig in (signal.SIGINT, signal.SIGTERM):  # SIGINT too: a script's '&' ignores it
        signal.signal(sig, _interrupt)
    status = 0
    try:
        graph = Graph(specs, args.log_dir, COMPOSED if args.composed else PROCESSES,
                      args.namespace)
    except GraphError as err:
        print(f'hexabio graph: {err}', file=sys.stderr)
        return 2
    try:
        graph.start()
        graph.wait_ready(args.ready_timeout)
        where = '' if graph.namespace == '/' else f' in {graph.namespace}'
        print(f'graph ready ({graph.mode}){where}: {", ".join(graph.names)}; logs in '
              f'{args.log_dir}; Ctrl-C stops it', flush=True)
        reported: set[str] = set()
        while len(reported) < len(graph.names):
            time.sleep(0.5)
            for name, running in graph.alive().items():
                if not running and name not in reported:
                    print(f'{name} exited; see {args.log_dir}', file=sys.stderr, flush=True)
                    reported.add(name)
        status = 1
    except KeyboardInterrupt:
        pass
    except GraphError as err:
        print(f'hexabio graph: {err}', file=sys.stderr)
        status = 1
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):  # stop() escalates by itself
            signal.signal(sig, signal.SIG_IGN)
        codes = graph.stop()
        print('stopped: ' + ', '.join(f'{n} {c}' for n, c in codes.items()), flush=True)
    return status or int(any(c != 0 for c in codes.values()))
