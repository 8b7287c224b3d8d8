"""The preload_optimiser node in its own process: a separate rclpy process feeds it the
platform pose, twist and load-cell wrench and reads preload/solution back: a feasible
preload, an infeasible demand reported with the leg and the last preload held, and stale
inputs refused."""
import json
import subprocess
import sys

import numpy as np
import pytest

FEEDER = r'''
import json, sys, time
import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hexabio_msgs.msg import PreloadSolution
import hexabio_kinematics as hk
from hexabio_core.nodes.common import QOS_STREAM
from hexabio_core.streams import TOPICS
from hexabio_core.nodes.wire import pose_bytes, stamp_pair, twist_bytes, wrench_bytes

rclpy.init()
node = rclpy.create_node('preload_feeder')
pubs = {k: node.create_publisher(t, TOPICS[k], QOS_STREAM) for k, t in (
    ('platform_pose', PoseStamped), ('platform_twist', TwistStamped),
    ('load_cell_wrench', WrenchStamped))}
got = []
node.create_subscription(PreloadSolution, TOPICS['preload_solution'], got.append, QOS_STREAM)
rig = hk.default_rig()
phases = [('ok', np.zeros(6), 1.5), ('infeasible', np.array([40000.0, 0, 0, 0, 0, 0]), 1.0),
          ('stale', None, 0.6)]
t_end = time.monotonic() + 30
while not all(p.get_subscription_count() for p in pubs.values()) and time.monotonic() < t_end:
    rclpy.spin_once(node, timeout_sec=0.05)
out = {}
for name, wrench, seconds in phases:
    got.clear()
    t1 = time.monotonic() + seconds
    while time.monotonic() < t1:
        if wrench is not None:
            st = stamp_pair(time.time())
            pubs['platform_pose'].publish(pose_bytes(rig.T_home, st, 'base'))
            pubs['platform_twist'].publish(twist_bytes(np.zeros(6), st, 'base'))
            pubs['load_cell_wrench'].publish(wrench_bytes(wrench, st, 'load_cell'))
        rclpy.spin_once(node, timeout_sec=0.002)
    last = got[-10:]
    out[name] = {'n': len(got), 'status': [m.status for m in last],
                 'solver': [m.solver for m in last],
                 'redundant_force': [m.redundant_force for m in last],
                 'actuator_force': [list(m.actuator_force) for m in last],
                 'violated_leg': [m.violated_leg for m in last],
                 'message': last[-1].message if last else ''}
print(json.dumps(out))
'''


# the QP path with heavy smoothing from the first cycle's 0 N (issue #18: OSQP held 0 N,
# INVALID, for good at smoothing 1e6)
@pytest.mark.parametrize('solver, smoothing', [('closed_form', 0.0), ('proxsuite', 1e6)])
def test_preload_node_solves_reports_and_holds(install_dir, spawn, solver, smoothing):
    exe = install_dir / 'hexabio_preload' / 'lib' / 'hexabio_preload' / 'preload_optimiser'
    node = spawn('preload', exe, '--ros-args', '-p', 'rate:=200.0', '-p', 'margin:=100.0',
                 '-p', f'solver:={solver}', '-p', f'smoothing:={smoothing!r}')
    feeder = subprocess.run([sys.executable, '-c', FEEDER], capture_output=True, text=True,
                            timeout=120)
    assert feeder.returncode == 0, feeder.stderr + node.log.read_text()
    r = json.loads(feeder.stdout.splitlines()[-1])
    ok = r['ok']
    assert ok['n'] > 100 and set(ok['status']) == {0}, (r, node.log.read_text())
    assert set(ok['solver']) == {1 if solver == 'closed_form' else 0}  # SOLVER_*
    assert -6000.0 <= ok['redundant_force'][-1] <= -150.0
    assert min(ok['actuator_force'][-1]) >= 100.0 - 1e-6  # backlash-free
    bad = r['infeasible']
    assert set(bad['status']) == {1} and all(v >= 0 for v in bad['violated_leg'])
    assert 'backlash-free' in bad['message']
    # the last feasible preload is held, and nothing NaN is published
    np.testing.assert_allclose(bad['redundant_force'][-1], ok['redundant_force'][-1])
    assert np.isfinite(bad['actuator_force']).all()
    stale = r['stale']
    assert set(stale['status']) == {2} and 'stale input' in stale['message']
    np.testing.assert_allclose(stale['redundant_force'][-1], ok['redundant_force'][-1])
