"""leg_servo's run-time parameters, in a real rclpy node in its own process: a change of
one gain keeps the others (every ServoParams field leg_servo declares)."""
import json
import subprocess
import sys

SCRIPT = r'''
import json
import rclpy
from rclpy.parameter import Parameter
from hexabio_control.nodes.leg_servo_node import LegServoNode
rclpy.init()
node = LegServoNode()
out = []
for name, value in (('blend_frequency', 20.0), ('kp', 200.0), ('kp', -1.0)):
    ok = node.set_parameters([Parameter(name, value=value)])[0].successful
    p = node.core.params
    out.append({'ok': ok, 'kp': p.kp, 'blend_frequency': p.blend_frequency})
node.destroy_node()
rclpy.shutdown()
print(json.dumps(out))
'''


def test_changing_one_gain_keeps_the_others():
    r = subprocess.run([sys.executable, '-c', SCRIPT], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    first, second, bad = json.loads(r.stdout.splitlines()[-1])
    assert first['ok'] and first['blend_frequency'] == 20.0
    assert second['ok'] and second['kp'] == 200.0
    assert second['blend_frequency'] == 20.0  # not reset to the default by the kp change
    assert not bad['ok'] and bad['kp'] == 200.0  # refused, the running gains stay
