"""The joint_load_controller node in its own process, closed through DDS around a plant in a
second process: the plant follows the node's setpoints exactly and answers with a spring's
wrench (ry) at the COR. The node holds home until TRIAL_START, then tracks the protocol's
moment; when the plant falls silent it aborts (FAULT, TrialEvent ABORT) and holds."""
import json
import subprocess
import sys

import yaml

PLANT = r'''
import json, sys, time
import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from hexabio_msgs.msg import Fault, LoadControlStatus, TrialEvent
import hexabio_kinematics as hk
from hexabio_control.joint_frames import offset_from_cor_pose
from hexabio_core.nodes.common import QOS_EVENTS, QOS_STREAM
from hexabio_core.streams import TOPICS
from hexabio_core.nodes.wire import pose_bytes, read_pose, stamp_pair, wrench_bytes

K = 100.0  # N*m/rad about ry; the other DOFs stiff and centred
rig = hk.default_rig()
T_home_cor = rig.T_home @ rig.T_platform_cor
rclpy.init()
node = rclpy.create_node('plant')
pub_pose = node.create_publisher(PoseStamped, TOPICS['specimen_pose'], QOS_STREAM)
pub_wrench = node.create_publisher(WrenchStamped, TOPICS['specimen_wrench'], QOS_STREAM)
pub_event = node.create_publisher(TrialEvent, TOPICS['trial_events'], QOS_EVENTS)
latest = {}
node.create_subscription(PoseStamped, TOPICS['setpoint_pose'],
                         lambda d: latest.__setitem__('T', read_pose(d)[1]), QOS_STREAM, raw=True)
status, faults, events = [], [], []
node.create_subscription(LoadControlStatus, TOPICS['load_control_status'], status.append,
                         QOS_STREAM)
node.create_subscription(Fault, TOPICS['faults'], faults.append, QOS_EVENTS)
node.create_subscription(TrialEvent, TOPICS['trial_events'], events.append, QOS_EVENTS)

def spin(seconds, plant=True):
    t1 = time.monotonic() + seconds
    while time.monotonic() < t1:
        if plant and 'T' in latest:
            T_cor = latest['T'] @ rig.T_platform_cor
            q = offset_from_cor_pose(T_home_cor, T_cor)
            w = -np.array([1e5, 1e5, 1e6, 300.0, K, 300.0]) * q
            st = stamp_pair(time.time())
            pub_pose.publish(pose_bytes(T_cor, st, 'base'))
            pub_wrench.publish(wrench_bytes(w, st, 'specimen_cor'))
        rclpy.spin_once(node, timeout_sec=0.001)

t_end = time.monotonic() + 60
while pub_event.get_subscription_count() == 0 or 'T' not in latest:
    rclpy.spin_once(node, timeout_sec=0.05)
    assert time.monotonic() < t_end, 'node not up'
spin(0.5)
out = {'before': [list(m.target) + [m.active] for m in status[-5:]],
       'home_offset': offset_from_cor_pose(T_home_cor, latest['T'] @ rig.T_platform_cor).tolist()}
status.clear()
ev = TrialEvent(event=TrialEvent.EVENT_TRIAL_START, message='test')
ev.header.stamp = node.get_clock().now().to_msg()
pub_event.publish(ev)
spin(4.0)
out['run'] = [[m.target[4], m.measured[4], m.error[4], m.active] for m in status]
status.clear()
spin(1.0, plant=False)  # silence: the node must abort and hold
out['faults'] = [(f.severity, f.code, f.message) for f in faults]
out['aborts'] = [e.message for e in events if e.event == TrialEvent.EVENT_ABORT]
out['after'] = [[m.active] + list(m.velocity_command) for m in status[-20:]]
print(json.dumps(out))
'''


def test_node_tracks_holds_home_and_aborts_on_stale_input(install_dir, spawn, tmp_path):
    protocol = tmp_path / 'p.yaml'
    protocol.write_text(yaml.safe_dump({
        'kind': 'joint_load', 'name': 'node_test', 'primary': 'ry', 'modes': {'ry': 'load'},
        'move_time': 0.2, 'phases': [{'name': 'flex', 'cycles': 3, 'axes': {
            'ry': {'waveform': 'sine', 'amplitude': 3.0, 'frequency': 0.5}}}]}))
    exe = install_dir / 'hexabio_control' / 'lib' / 'hexabio_control' / 'joint_load_controller'
    node = spawn('jlc', exe, '--ros-args', '-p', f'protocol:={protocol}',
                 '-p', 'stale_timeout:=0.2')
    plant = subprocess.run([sys.executable, '-c', PLANT], capture_output=True, text=True,
                           timeout=180)
    assert plant.returncode == 0, plant.stderr + node.log.read_text()
    r = json.loads(plant.stdout.splitlines()[-1])
    # before the start: home, inactive
    assert r['before'] and not any(row[-1] for row in r['before'])
    assert max(abs(v) for v in r['home_offset']) < 1e-9
    run = r['run']
    active = [row for row in run if row[3]]
    assert len(active) > 200, (len(run), node.log.read_text())  # ~250 Hz for 3.8 s
    # the moment follows the 3 N*m sine through a real DDS loop: RMS error < 10 % of peak
    tail = active[len(active) // 3:]
    rms = (sum(row[2] ** 2 for row in tail) / len(tail)) ** 0.5
    assert rms < 0.3, rms
    assert max(abs(row[1]) for row in tail) > 2.0  # it really moved
    # silence: a FAULT naming the stale input, one ABORT event, then a hold
    assert any(sev == 2 and 'stale input' in msg for sev, _, msg in r['faults']), r['faults']
    assert len(r['aborts']) == 1 and 'stale input' in r['aborts'][0]
    assert r['after'] and all(not row[0] and not any(row[1:]) for row in r['after'])
