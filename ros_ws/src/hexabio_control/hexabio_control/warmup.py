"""Compile the controllers' numba kernels into their on-disk cache (after a build)."""
from __future__ import annotations

import time

import numpy as np

from hexabio_control.protocol import load_protocol, platform_setpoint, protocol_path
from hexabio_control.servo import CONTROLLERS, LegServo, ServoParams
from hexabio_kinematics import default_rig, inverse_kinematics


def main() -> None:
    t0 = time.perf_counter()
    rig = default_rig()
    protocol = load_protocol(protocol_path('demo'))
    L = inverse_kinematics(rig, rig.T_home)
    T = np.array(rig.T_home)  # writable, as a node's poses are: numba compiles per layout
    for controller in CONTROLLERS:
        servo = LegServo(rig, ServoParams(controller=controller))
        for k in range(3):
            offset, rate = protocol.setpoint(k * 1e-3)
            servo.set_setpoint(*platform_setpoint(rig, offset, rate))
            servo.update(L, np.zeros(6), T, np.zeros(6), np.zeros(6))
    print(f'hexabio_control: kernels ready in {time.perf_counter() - t0:.1f} s')


if __name__ == '__main__':
    main()
