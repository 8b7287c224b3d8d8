"""console: the operator console (thesis Fig 6.3), a local web page served by this node.

    console [--host 127.0.0.1] [--port 8080] [--port-file FILE] [--out out]
    hexabio console ...                         (the same)

The page picks a rig, specimen and protocol (shipped or uploaded), controller, preload and
clock, starts the trial as the ordinary CLI command, shows it live (command vs measured
per DOF, loads at the COR, leg forces with the backlash band, the preload solution, load
control, faults and events, progress), ABORTs it, and opens its report and every earlier
one under out/. Port 0 takes a free port (printed, and written to --port-file). Bound to
anything but 127.0.0.1, ::1 or localhost, every request needs the printed URL's token.

The stream subscriptions keep only each stream's newest raw message (best effort, depth 1,
in both clocks: no publisher ever waits for the console), and no Python runs per message:
they belong to a second node that no executor spins, and a 20 Hz timer takes the one sample
each reader holds and decodes it into the live buffers (hexabio_bringup.console.live),
which the page reads at ~10 Hz. (Measured on the demo in lockstep, 2 cores: a callback per
message, ~5000 a second, cost the console ~11 % of a core the rig's five processes need.)
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

from ament_index_python.packages import get_package_share_directory
from geometry_msgs.msg import PoseStamped, WrenchStamped
from hexabio_msgs.msg import (
    Fault,
    LegCommands,
    LegStates,
    LoadControlStatus,
    PreloadSolution,
    TrialEvent,
)
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from hexabio_bringup.console.live import LiveData, progress, RateMeter
from hexabio_bringup.console.server import (
    CONSOLE_PARAMS,
    ConsoleApp,
    ConsoleServer,
    new_token,
)
from hexabio_bringup.console.trials import TrialManager
from hexabio_core.nodes.common import (
    io_node,
    never_called,
    QOS_CONTROL,
    QOS_EVENTS,
    run,
    take_raw,
)
from hexabio_core.nodes.faults import FaultPublisher
from hexabio_core.nodes.parameters import declare_table
from hexabio_core.nodes.wire import (
    codec,
    LegCommandsView,
    LegStatesView,
    read_pose,
    read_spatial,
    stamp_ns,
)
from hexabio_core.schema import load_yaml
from hexabio_core.streams import NAMES
from hexabio_kinematics import default_rig, load_rig
from hexabio_kinematics.workspace import cor_offsets
from hexabio_preload.optimizer import PreloadParams

DECODE_PERIOD = 0.05  # s: the newest sample of each stream, 20 times a second
# the raw streams the page shows (key in NAMES): only the newest message of each is kept
RAW_STREAMS = ('setpoint_pose', 'platform_pose', 'specimen_wrench', 'legs_state',
               'legs_command', 'preload_solution', 'load_control_status')
FAULT_CODES = {getattr(Fault, n): n for n in dir(Fault) if n.startswith('FAULT_')}
EVENTS = {getattr(TrialEvent, n): n[len('EVENT_'):] for n in dir(TrialEvent)
          if n.startswith('EVENT_')}
MODES = {getattr(LegCommands, n): n[len('MODE_'):] for n in dir(LegCommands)
         if n.startswith('MODE_')}
LOAD_MODES = {getattr(LoadControlStatus, n): n[len('MODE_'):] for n in dir(LoadControlStatus)
              if n.startswith('MODE_')}
PRELOAD_STATUS = {getattr(PreloadSolution, n): n[len('STATUS_'):]
                  for n in dir(PreloadSolution) if n.startswith('STATUS_')}


def backlash_margin() -> float:
    """The preload's least actuator-leg force, N: preload_optimiser's ``margin``.

    From its installed config (share/hexabio_preload/config/preload_optimiser.yaml), else
    the core's default.
    """
    try:
        path = (Path(get_package_share_directory('hexabio_preload')) / 'config'
                / 'preload_optimiser.yaml')
        doc = load_yaml(path)
        return float(next(iter(doc.values()))['ros__parameters']['margin'])
    except Exception:  # noqa: BLE001 - no installed file: the core's default is the truth
        return float(PreloadParams().margin)


class ConsoleNode(Node):

    def __init__(self):
        super().__init__('console')
        config = declare_table(self, CONSOLE_PARAMS)
        host, port, port_file = config['host'], config['port'], config['port_file']
        self.live = LiveData()
        self.rate = RateMeter()
        self.margin = backlash_margin()
        self._trial: dict | None = None
        self._rig = self._load_rig(None)  # the running trial's: COR offsets of its poses
        self._origin: float | None = None
        self._stamp: float | None = None
        self._stamp_pair = (0, 0)
        self._mode = None
        self._aborted = False
        # never spun: its readers keep the newest sample (depth 1) for _take
        self._streams = io_node(self)
        self._readers = {key: self._streams.create_subscription(
            _msg_class(key), NAMES[key], never_called, QOS_CONTROL, raw=True)
            for key in RAW_STREAMS}
        self.create_subscription(Fault, NAMES['faults'], self._on_fault, QOS_EVENTS)
        self.create_subscription(TrialEvent, NAMES['trial_events'], self._on_event,
                                 QOS_EVENTS)
        self.faults = FaultPublisher(self, source='console')
        self.create_timer(DECODE_PERIOD, self._decode)
        self.manager = TrialManager(Path(config['out_dir']), on_start=self._on_trial_start)
        app = ConsoleApp(self.manager, self.live, self.abort, self.progress, new_token(host))
        self.server = ConsoleServer(app, host, port)
        self.server.start()
        if port_file:
            Path(port_file).write_text(f'{self.server.port}\n')
        self.get_logger().info(f'console at {self.server.url}')
        print(f'hexabio console: open {self.server.url}', flush=True)

    # ---- inputs ----------------------------------------------------------------------
    def _take(self) -> dict[str, bytes]:
        """The newest raw sample of each stream whose reader got one since the last take."""
        fresh = {}
        for key, sub in self._readers.items():
            for data, _ in take_raw(sub, 1):
                fresh[key] = data
        return fresh

    def _on_fault(self, msg: Fault) -> None:
        self.live.add_log({
            'kind': 'fault', 'severity': 'FAULT' if msg.severity == Fault.SEVERITY_FAULT
            else 'WARN', 'code': FAULT_CODES.get(msg.code, str(msg.code)),
            'source': msg.source, 'field': msg.field, 'message': msg.message,
            'stamp': msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec})
        if msg.severity == Fault.SEVERITY_FAULT:
            self.live.set_state(fault=f'{msg.source}: {msg.message}')

    def _on_event(self, msg: TrialEvent) -> None:
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self.live.add_log({'kind': 'event', 'event': EVENTS.get(msg.event, str(msg.event)),
                           'phase': msg.phase, 'cycle': msg.cycle, 'message': msg.message,
                           'stamp': stamp})
        if (msg.event == TrialEvent.EVENT_TRIAL_START and self._trial is not None
                and self._trial['clock'] == 'realtime'):
            self._origin = stamp - self._trial['settle']

    # ---- the 20 Hz decode ------------------------------------------------------------
    def _decode(self) -> None:
        fresh = self._take()
        live = self.live
        try:
            if 'legs_state' in fresh:
                s = LegStatesView(fresh['legs_state'])
                self._stamp, self._stamp_pair = s.stamp, s.stamp_pair
                if self._origin is None and self._trial is not None:
                    self._origin = 0.0 if self._trial['clock'] == 'lockstep' else s.stamp
                self.rate.add(time.monotonic(), s.stamp)
                live.append('legs', s.stamp, [*s.actuator_force, s.redundant_force])
                live.set_state(rig_status=('OK', 'HOLDING', 'FAULT')[min(s.status, 2)],
                               stamp=s.stamp)
            for key, series in (('setpoint_pose', 'command'), ('platform_pose', 'measured')):
                if key in fresh:
                    t, T = read_pose(fresh[key])
                    live.append(series, t, cor_offsets(self._rig, T)[0])
            if 'specimen_wrench' in fresh:
                t, w = read_spatial(fresh['specimen_wrench'], WrenchStamped)
                live.append('wrench', t, w)
            if 'legs_command' in fresh:
                c = LegCommandsView(fresh['legs_command'])
                mode = MODES.get(c.mode, str(c.mode))
                if mode == 'HOLD' and self._mode not in (None, 'HOLD'):
                    live.add_log({'kind': 'hold', 'source': 'leg_servo', 'stamp': c.stamp,
                                  'message': 'legs/command MODE_HOLD: the legs are braked'})
                    live.set_state(held_at=c.stamp)
                self._mode = mode
                live.set_state(command_mode=mode)
            if 'preload_solution' in fresh:
                p = deserialize_message(fresh['preload_solution'], PreloadSolution)
                t = p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec
                live.append('preload', t, [p.redundant_force, p.min_margin])
                live.set_state(preload_status=PRELOAD_STATUS.get(p.status, str(p.status)),
                               preload_message=p.message, violated_leg=p.violated_leg)
            if 'load_control_status' in fresh:
                self._load_status(fresh['load_control_status'])
        except ValueError as err:  # a payload of another layout: say so once per tick
            live.set_state(decode_error=str(err))

    def _load_status(self, data: bytes) -> None:
        v = codec(LoadControlStatus).unpack(data)
        t = stamp_ns(data) * 1e-9
        modes, target, measured = v[2:8], v[8:14], v[14:20]
        self.live.append('load_target', t, target)
        self.live.append('load_measured', t, measured)
        self.live.set_state(load_modes=[LOAD_MODES.get(m, str(m)) for m in modes],
                            load_active=bool(v[-1]))

    # ---- trials ----------------------------------------------------------------------
    def _load_rig(self, rig_file: str | None):
        return load_rig(rig_file) if rig_file else default_rig()

    def _on_trial_start(self, info: dict) -> None:
        """A trial process started (an HTTP thread): forget the last trial's live data."""
        self._rig = self._load_rig(info.get('rig_file'))
        self._trial = info
        self._origin = self._stamp = None
        self._mode = None
        self._aborted = False
        self.rate.clear()
        self.live.clear()
        self.live.set_state(backlash_margin=self.margin, kind=info['kind'],
                            trial_id=info['id'])
        self.live.add_log({'kind': 'console', 'source': 'console', 'stamp': None,
                           'message': f'started {info["command"]}'})

    def progress(self) -> dict:
        trial = self._trial
        total = trial['total'] if trial else 0.0
        return {**progress(self._stamp, self._origin, total, self.rate.rate()),
                'origin': self._origin, 'aborted': self._aborted}

    def abort(self) -> dict:
        """ABORT: a FAULT_OPERATOR_ABORT on faults.

        leg_servo holds, the runner ends the trial with its report. The fault is stamped
        with the newest state's stamp (simulation time in lockstep). A trial whose graph
        has not streamed yet has its process interrupted as well.
        """
        self.faults.publish(Fault.FAULT_OPERATOR_ABORT, 'operator pressed ABORT',
                            severity=Fault.SEVERITY_FAULT, stamp=self._stamp_pair)
        self._aborted = True
        self.manager.mark_aborted()
        interrupted = self._stamp is None and self.manager.interrupt()
        self.live.set_state(operator_abort=True)
        self.live.add_log({'kind': 'console', 'source': 'console', 'stamp': self._stamp,
                           'message': 'ABORT published (FAULT_OPERATOR_ABORT)'
                           + ('; the trial had not started: its process interrupted'
                              if interrupted else '')})
        return {'published': True, 'interrupted': interrupted}

    def close(self) -> None:
        self.server.stop()
        self.manager.shutdown()
        self._streams.destroy_node()


def _msg_class(key: str):
    return {'setpoint_pose': PoseStamped, 'platform_pose': PoseStamped,
            'specimen_wrench': WrenchStamped, 'legs_state': LegStates,
            'legs_command': LegCommands, 'preload_solution': PreloadSolution,
            'load_control_status': LoadControlStatus}[key]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='hexabio console', description=__doc__.split('\n')[0],
                                epilog='ROS arguments may follow --ros-args.')
    p.add_argument('--host', default='127.0.0.1',
                   help='address to serve on (default 127.0.0.1; beyond 127.0.0.1, ::1 and '
                        'localhost every request needs the printed token)')
    p.add_argument('--port', type=int, default=8080, help='TCP port (0: a free one)')
    p.add_argument('--port-file', type=Path, help='write the bound port to this file')
    p.add_argument('--out', type=Path, default=Path('out'),
                   help='output root (default out/): trials go to OUT/console/<id>')
    return p


def main(argv: list[str] | None = None) -> int:
    """``console`` and ``hexabio console``: serve the page until Ctrl-C; prints the URL."""
    argv = sys.argv[1:] if argv is None else list(argv)
    ros = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    args = build_parser().parse_args(argv[:len(argv) - len(ros)])
    params = ['-p', f'host:={args.host}', '-p', f'port:={args.port}',
              '-p', f'out_dir:={args.out.resolve()}']
    if args.port_file is not None:
        params += ['-p', f'port_file:={args.port_file.resolve()}']
    ros = ros[1:] if ros else []
    return run(ConsoleNode, ['console', '--ros-args', *params, *ros])


if __name__ == '__main__':
    sys.exit(main())
