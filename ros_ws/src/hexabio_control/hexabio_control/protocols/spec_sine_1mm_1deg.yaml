# Specification test: a 1 mm / 1 deg sinusoid on each axis in turn, at 1 Hz (Table 1.1 of
# Ding (2013) lists typical rates of this order), 1 lead-in cycle then 3 analysed cycles
# per axis. A sine starts at 0 with its peak rate (6.3 mm/s, 6.3 deg/s): a velocity step
# whose transient (~0.2 mrad for 20 ms) is the drive's response to a step, not tracking
# accuracy, so the first cycle is not analysed (Table 6.1 reports steady sinusoidal
# tracking).
# Timeline: 2 s move, then 6 x (0.5 s pause, 4 s motion, 0.5 s pause): 32 s.
name: spec_sine_1mm_1deg
description: >-
  Specification test: 1 mm (x, y, z) and 1 deg (rx, ry, rz) sinusoids at 1 Hz, one axis at a
  time, a lead-in cycle then 3 analysed cycles each.
start_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # m, rad: offset of the COR from its home pose
move_time: 2.0  # s
preconditioning_cycles: 1  # the lead-in cycle
phases:
  # amplitudes m and rad (1 deg = 0.017453292519943295 rad), frequency Hz
  - name: sine_x
    pause_before: 0.5
    pause_after: 0.5
    cycles: 3
    axes:
      x: {waveform: sine, amplitude: 0.001, frequency: 1.0}
  - name: sine_y
    pause_before: 0.5
    pause_after: 0.5
    cycles: 3
    axes:
      y: {waveform: sine, amplitude: 0.001, frequency: 1.0}
  - name: sine_z
    pause_before: 0.5
    pause_after: 0.5
    cycles: 3
    axes:
      z: {waveform: sine, amplitude: 0.001, frequency: 1.0}
  - name: sine_rx
    pause_before: 0.5
    pause_after: 0.5
    cycles: 3
    axes:
      rx: {waveform: sine, amplitude: 0.017453292519943295, frequency: 1.0}
  - name: sine_ry
    pause_before: 0.5
    pause_after: 0.5
    cycles: 3
    axes:
      ry: {waveform: sine, amplitude: 0.017453292519943295, frequency: 1.0}
  - name: sine_rz
    pause_before: 0.5
    pause_after: 0.5
    cycles: 3
    axes:
      rz: {waveform: sine, amplitude: 0.017453292519943295, frequency: 1.0}
