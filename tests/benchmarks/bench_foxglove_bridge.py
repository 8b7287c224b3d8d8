"""The Foxglove bridge's cost to the graph (issue #15): late cycles of a real-time trial and the
wall time of a lockstep trial, without the bridge, with it idle, with a client subscribed to
every channel, and with that client plus one that subscribes to everything and never reads.

    source tools/env.sh
    python tests/benchmarks/bench_foxglove_bridge.py [--protocol demo] [--runs 1]

Each case runs ``hexabio trial --protocol P --clock realtime`` and ``hexabio trial --protocol P``
(lockstep) in a fresh ROS domain; the bridge (``foxglove_bridge``, port 0) and its clients
(tests/benchmarks/bench_foxglove_bridge.py --client, a process each, speaking the Foxglove
WebSocket protocol as the app does and subscribing to each channel as it is advertised) are
started before the trial and stopped after it. From report.json: the real-time trial's late
cycles (the rig's sample periods over 1.5 x nominal, the trial's timing figures) and the
stale-state holds and late cycles of leg_servo and sim_rig's diagnostics counters; the
lockstep trial's stepping wall time and real-time factor. The reading client prints the
messages it received; the bridge's own diagnostics (messages forwarded) come from its log.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time

CASES = ('no bridge', 'bridge, no client', 'bridge + reader', 'bridge + reader + stalled')


# ---- the clients -----------------------------------------------------------------------------
COUNTS = {'frames': 0, 'channels': 0}  # printed when the client is stopped


async def _client(port: int, read: bool, seconds: float) -> None:
    import websockets

    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=['foxglove.sdk.v1'],
                                  proxy=None, max_size=None, max_queue=16) as ws:
        subscribed: set[int] = set()
        end = time.monotonic() + seconds
        stalled = False
        while (left := end - time.monotonic()) > 0:
            if stalled:  # never reads again: the socket fills, the server drops for it
                await asyncio.sleep(left)
                break
            try:
                message = await asyncio.wait_for(ws.recv(), left)
            except asyncio.TimeoutError:
                break
            if isinstance(message, bytes):
                COUNTS['frames'] += 1
                continue
            op = json.loads(message)
            if op['op'] == 'advertise':
                new = [c['id'] for c in op['channels'] if c['id'] not in subscribed]
                subscribed.update(new)
                COUNTS['channels'] = len(subscribed)
                await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': i, 'channelId': i} for i in new]}))
                # the stalled client stops once the trial's streams are there
                stalled = not read and len(subscribed) >= 8


def client_main(argv: list[str]) -> None:
    p = argparse.ArgumentParser()
    p.add_argument('--client', action='store_true')
    p.add_argument('--port-file', required=True)
    p.add_argument('--stall', action='store_true')
    p.add_argument('--seconds', type=float, default=600.0)
    args = p.parse_args(argv)
    path = Path(args.port_file)
    while not path.is_file():
        time.sleep(0.05)
    def stopped(*_):  # SIGINT after the trial: the counts at once, no closing handshake
        print(json.dumps(COUNTS), flush=True)
        os._exit(0)

    signal.signal(signal.SIGINT, stopped)
    asyncio.run(_client(int(path.read_text()), not args.stall, args.seconds))
    print(json.dumps(COUNTS), flush=True)


# ---- the trials ------------------------------------------------------------------------------
def _start(log: Path, *cmd, env) -> subprocess.Popen:
    with open(log, 'w') as f:
        return subprocess.Popen([str(c) for c in cmd], stdout=f, stderr=subprocess.STDOUT,
                                env=env, text=True)


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def run_case(case: str, clock: str, protocol: str, work: Path, domain: int) -> dict:
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain)}
    work.mkdir(parents=True)
    helpers = []
    port_file = work / 'port'
    if case != 'no bridge':
        helpers.append(_start(work / 'bridge.log', 'foxglove_bridge', '--ros-args', '-p',
                              'port:=0', '-p', f'port_file:={port_file}', env=env))
    if 'reader' in case:
        helpers.append(_start(work / 'reader.log', sys.executable, __file__, '--client',
                              '--port-file', port_file, env=env))
    if 'stalled' in case:
        helpers.append(_start(work / 'stalled.log', sys.executable, __file__, '--client',
                              '--stall', '--port-file', port_file, env=env))
    if helpers:
        deadline = time.monotonic() + 60
        while not port_file.is_file():
            if time.monotonic() > deadline or helpers[0].poll() is not None:
                raise SystemExit(f'the bridge did not start:\n'
                                 f'{(work / "bridge.log").read_text()[-2000:]}')
            time.sleep(0.1)
        time.sleep(1.0)  # clients connected
    out = work / 'trial'
    cmd = ['hexabio', 'trial', '--protocol', protocol, '--quiet', '--out', str(out),
           '--clock', clock]
    t0 = time.monotonic()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.monotonic() - t0
    for process in reversed(helpers):
        _stop(process)
    if r.returncode not in (0, 1):  # 1: an invalid trial (too many late cycles): a figure
        raise SystemExit(f'{" ".join(cmd)} failed ({r.returncode}):\n{r.stderr[-2000:]}')
    report = json.loads((out / 'report.json').read_text())
    reader = work / 'reader.log'
    frames = None
    if reader.is_file():
        lines = [ln for ln in reader.read_text().splitlines() if ln.startswith('{')]
        frames = json.loads(lines[-1])['frames'] if lines else None
    bridge = work / 'bridge.log'
    forwarded = None
    if bridge.is_file():
        found = re.findall(r'stopped: (\d+) messages forwarded', bridge.read_text())
        forwarded = int(found[-1]) if found else None
    return {'report': report, 'wall': wall, 'frames': frames, 'forwarded': forwarded,
            'valid': r.returncode == 0}


def _diag(report: dict, node: str, key: str):
    value = report.get('run', {}).get('diagnostics', {}).get(node, {}).get(key)
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def _late(report: dict):
    """The rig's sample periods over 1.5 x nominal, from the report's timing figures."""
    period = report.get('timing', {}).get('/hexabio/legs/state', {}).get('stamp_period', {})
    return period.get('late_count'), period.get('late_fraction')


def _fmt(value, spec: str) -> str:
    return '-' if value is None else format(value, spec)


def main() -> None:
    if '--client' in sys.argv:
        client_main(sys.argv[1:])
        return
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--protocol', default='demo')
    p.add_argument('--runs', type=int, default=1)
    p.add_argument('--keep', help='keep the trials in this directory')
    args = p.parse_args()
    base = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix='bench-foxglove-'))
    domain = 150 + os.getpid() % 50
    rows = []
    for k in range(args.runs):
        for case in CASES:
            rt = run_case(case, 'realtime', args.protocol, base / f'{k}' / case / 'rt', domain)
            ls = run_case(case, 'lockstep', args.protocol, base / f'{k}' / case / 'ls', domain)
            rows.append((case, rt, ls))
            count, fraction = _late(rt['report'])
            print(f'{case}: realtime late {count} ({fraction}), lockstep '
                  f'{ls["report"]["run"].get("stream_wall_time")} s', flush=True)
    print()
    print(f'protocol {args.protocol}; realtime: late = rig sample periods > 1.5 ms; '
          f'stale holds / late cycles: leg_servo, sim_rig counters')
    print(f'{"case":28s} {"late":>6s} {"late %":>7s} {"servo stale":>11s} '
          f'{"rig late":>8s} {"overrun":>7s} {"valid":>5s} {"frames":>8s} | '
          f'{"lockstep wall s":>15s} {"RTF":>5s} {"frames":>8s}')
    for case, rt, ls in rows:
        count, fraction = _late(rt['report'])
        stale = _diag(rt['report'], 'leg_servo', 'stale_states')
        rig_late = _diag(rt['report'], 'sim_rig', 'late_cycles')
        overruns = _diag(rt['report'], 'sim_rig', 'overruns')
        run = ls['report']['run']
        print(f'{case:28s} {_fmt(count, "6d")} {_fmt(fraction and 100 * fraction, "7.2f")} '
              f'{_fmt(stale, "11.0f")} {_fmt(rig_late, "8.0f")} {_fmt(overruns, "7.0f")} '
              f'{str(rt["valid"]):>5s} '
              f'{_fmt(rt["frames"], "8d")} | {_fmt(run.get("stream_wall_time"), "15.2f")} '
              f'{_fmt(run.get("realtime_factor"), "5.2f")} {_fmt(ls["frames"], "8d")}')
    print('\nmessages the bridge forwarded (to all its clients) / the reader received:')
    for case, rt, ls in rows:
        if rt['forwarded'] is not None:
            print(f'  {case:28s} realtime {rt["forwarded"]} / {rt["frames"]}, lockstep '
                  f'{ls["forwarded"]} / {ls["frames"]}')
    print(f'\ntrials in {base}')


if __name__ == '__main__':
    main()
