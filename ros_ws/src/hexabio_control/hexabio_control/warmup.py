"""Compile the controllers' numba kernels into their on-disk cache (after a build)."""
from __future__ import annotations

import time

import numpy as np

from hexabio_control.protocol.cor import CorSetpoint
from hexabio_control.protocol.files import load_protocol, protocol_path
from hexabio_control.servo import CONTROLLERS, LegServo, ServoParams
from hexabio_kinematics import default_rig, inverse_kinematics


def prime(rig, controllers=CONTROLLERS) -> None:
    """Run throwaway servos through the demo's first setpoints, with and without a setpoint.

    A node calls this at start-up, so that loading the kernels from the cache (~20 ms at the
    first setpoint) does not stall the 1 kHz loop when the first setpoint arrives.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig the servos run on.
    controllers : sequence of str, optional
        The control laws to run (default: all, servo.CONTROLLERS).
    """
    protocol = load_protocol(protocol_path('demo'))
    L = inverse_kinematics(rig, rig.T_home)
    T = np.array(rig.T_home)  # writable, as a node's poses are: numba compiles per layout
    cor_setpoint = CorSetpoint(rig)
    for controller in controllers:
        servo = LegServo(rig, ServoParams(controller=controller))
        servo.update(L, np.zeros(6), T, np.zeros(6), np.zeros(6))
        for k in range(3):
            offset, rate = protocol.setpoint(k * 1e-3)
            servo.set_setpoint(*cor_setpoint(offset, rate))
            servo.update(L, np.zeros(6), T, np.zeros(6), np.zeros(6))


def main() -> None:
    """Compile the kernels on the default rig and print how long it took, s."""
    t0 = time.perf_counter()
    prime(default_rig())
    print(f'hexabio_control: kernels ready in {time.perf_counter() - t0:.1f} s')


if __name__ == '__main__':
    main()
