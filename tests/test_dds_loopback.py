"""DDS stays on loopback: with the environment tools/env.sh gives, a running rig graph (every
node in its own process, the recorder and a topic tool beside them) opens UDP sockets on
127.0.0.1 only, none on 0.0.0.0 or the machine's address, and its nodes still discover each
other and exchange data. Opting out (SUBNET, HEXABIO_DDS=network, a profile of one's own)
leaves Fast DDS as rmw_fastrtps configures it, which binds 0.0.0.0."""

import ipaddress
import os
from pathlib import Path
import select
import signal
import socket
import subprocess
import time

import pytest

from helpers.processes import REPO

PROFILE = REPO / 'tools' / 'fastdds_loopback.xml'
# What a user's shell may carry that would change the DDS set-up env.sh chooses.
DDS_VARIABLES = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS', 'HEXABIO_DDS',
                 'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                 'ROS_LOCALHOST_ONLY')


def sourced(command, **variables):
    """argv running ``command`` (a shell string) after ``source tools/env.sh``, and the
    environment to run it in: this one without the DDS variables, plus ``variables``."""
    env = {k: v for k, v in os.environ.items() if k not in DDS_VARIABLES}
    env.update(variables)
    return ['bash', '-c', f'source tools/env.sh && {command}'], env


# ---- sockets of a process, from /proc ------------------------------------------------------
def _address(hex_address, ipv6):
    host, port = hex_address.split(':')
    raw = bytes.fromhex(host)
    if ipv6:  # four 32-bit words, each in host (little-endian) order
        raw = b''.join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
        return ipaddress.ip_address(socket.inet_ntop(socket.AF_INET6, raw)), int(port, 16)
    return ipaddress.ip_address(socket.inet_ntop(socket.AF_INET, raw[::-1])), int(port, 16)


def inet_sockets(pid):
    """[(protocol, local address, port)] of the UDP and TCP sockets process ``pid`` holds: the
    socket inodes of /proc/PID/fd looked up in its network namespace's tables."""
    inodes = set()
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            target = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:  # closed meanwhile
            continue
        if target.startswith('socket:['):
            inodes.add(target[len('socket:['):-1])
    found = []
    for protocol in ('udp', 'udp6', 'tcp', 'tcp6'):
        with open(f'/proc/{pid}/net/{protocol}') as table:
            next(table)
            for line in table:
                fields = line.split()
                if fields[9] in inodes:
                    found.append((protocol, *_address(fields[1], protocol.endswith('6'))))
    return found


def descendants(pid):
    """pid and every process below it."""
    children = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / 'stat').read_text()
            except OSError:
                continue
            parent = int(stat.rpartition(')')[2].split()[1])
            children.setdefault(parent, []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        found.append(todo.pop())
        todo.extend(children.get(found[-1], []))
    return found


def not_loopback(sockets):
    """The sockets bound to anything but a loopback address (0.0.0.0 and :: included)."""
    return [s for s in sockets if not s[1].is_loopback]


def socket_table(pids):
    """{"pid command": sockets} of the processes that hold any."""
    table = {}
    for pid in pids:
        try:
            sockets = inet_sockets(pid)
            command = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        if sockets:
            name = next((Path(c.decode()).name for c in command[:2]
                         if c and not c.endswith(b'python3') and not c.endswith(b'python')),
                        '?')
            table[f'{pid} {name}'] = sockets
    return table


def print_table(title, table):
    print(f'{title}: {sum(map(len, table.values()))} sockets in {len(table)} processes')
    for process, sockets in table.items():
        print(f'  {process}: ' + ', '.join(f'{p} {a}:{port}' for p, a, port in sockets))


def read_line_until(process, text, timeout):
    """The process's stdout lines up to the first containing ``text`` (GraphError-free way to
    wait for `hexabio graph` to be ready); fails on exit or timeout."""
    lines, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([process.stdout], [], [], 1.0)
        if ready:
            line = process.stdout.readline()
            if not line:
                break
            lines.append(line)
            if text in line:
                return lines
    pytest.fail(f'no {text!r} from {process.args}:\n' + ''.join(lines))


# ---- the tests -----------------------------------------------------------------------------
def test_a_running_graph_binds_loopback_only_and_still_talks(install_dir, tmp_path):
    logs = tmp_path / 'logs'
    argv, env = sourced(f'exec hexabio graph --record {tmp_path / "bag"} --log-dir {logs} '
                        '--ready-timeout 120')
    graph = subprocess.Popen(argv, cwd=REPO, env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        read_line_until(graph, 'graph ready', timeout=180)
        # A tool in a process of its own: it must discover the graph and get its data.
        argv, env = sourced('exec hexabio topic hz /hexabio/platform/pose --duration 6 '
                            '--timeout 60')
        tool = subprocess.Popen(argv, cwd=REPO, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + 60
        while not socket_table(descendants(tool.pid)) and time.monotonic() < deadline:
            time.sleep(0.2)  # until the tool's participant is up
        time.sleep(1.0)
        table = socket_table(descendants(graph.pid) + descendants(tool.pid))
        out, _ = tool.communicate(timeout=120)
    finally:
        os.killpg(graph.pid, signal.SIGINT)
        graph_out, _ = graph.communicate(timeout=60)
    print_table('hexabio graph + topic hz', table)
    assert tool.returncode == 0 and 'average rate' in out, out
    # every node process, the graph's own probe and the echo tool hold sockets: all loopback
    assert len(table) >= 6, table
    assert all(any(p == 'udp' for p, _, _ in s) for s in table.values()), table
    assert not {k: not_loopback(s) for k, s in table.items() if not_loopback(s)}
    log_text = ''.join(f.read_text(errors='replace') for f in logs.glob('*.log'))
    assert 'XMLPARSER' not in log_text + out + graph_out, 'Fast DDS refused the profile'


def rclpy_sockets(**variables):
    """The sockets of one rclpy node's process, in the environment env.sh gives with
    ``variables`` set before it is sourced."""
    code = ('import rclpy, time, sys; rclpy.init(); n = rclpy.create_node("socket_probe"); '
            'print("up", flush=True); time.sleep(30)')
    argv, env = sourced(f"exec python -c '{code}'", **variables)
    process = subprocess.Popen(argv, cwd=REPO, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    try:
        read_line_until(process, 'up', timeout=60)
        return inet_sockets(process.pid)
    finally:
        process.kill()
        process.wait()


def test_opting_out_leaves_fast_dds_as_rmw_configures_it():
    """The same check on a node whose user opted out finds what LOCALHOST alone binds: the
    "before" of this fix, and proof that the check above can fail."""
    default = rclpy_sockets()
    network = rclpy_sockets(HEXABIO_DDS='network')
    print_table('one node, default', {'socket_probe': default})
    print_table('one node, HEXABIO_DDS=network', {'socket_probe': network})
    assert default and not not_loopback(default)
    assert any(a.is_unspecified for _, a, _ in not_loopback(network)), network


def dds_environment(**variables):
    """(range, FASTRTPS_DEFAULT_PROFILES_FILE, FASTDDS_DEFAULT_PROFILES_FILE) after sourcing
    env.sh twice with ``variables`` set before."""
    argv, env = sourced('source tools/env.sh && echo "$ROS_AUTOMATIC_DISCOVERY_RANGE '
                        '${FASTRTPS_DEFAULT_PROFILES_FILE:--} '
                        '${FASTDDS_DEFAULT_PROFILES_FILE:--}"',
                        **variables)
    result = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return tuple(result.stdout.split())


@pytest.mark.parametrize('variables, expected', [
    ({}, ('SYSTEM_DEFAULT', str(PROFILE), str(PROFILE))),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, ('SYSTEM_DEFAULT', str(PROFILE),
                                                      str(PROFILE))),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}, ('OFF', str(PROFILE), str(PROFILE))),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, ('SUBNET', '-', '-')),
    ({'HEXABIO_DDS': 'network'}, ('LOCALHOST', '-', '-')),
    ({'ROS_STATIC_PEERS': '192.0.2.7'}, ('LOCALHOST', '-', '-')),
    ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/lab/dds.xml'}, ('LOCALHOST', '/lab/dds.xml', '-')),
])
def test_env_sh_selects_the_profile_unless_the_user_opts_out(install_dir, variables, expected):
    assert dds_environment(**variables) == expected


def test_the_test_environment_has_the_profile(install_dir):
    """tools/run-tests (and .ci/run) give every test the profile, whatever the caller set."""
    if os.environ.get('HEXABIO_DDS') != 'loopback':
        pytest.skip('not run by tools/run-tests')
    assert os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(PROFILE)
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
