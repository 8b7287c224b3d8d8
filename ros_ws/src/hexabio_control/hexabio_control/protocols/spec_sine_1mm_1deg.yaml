# Specification test: a 1 mm / 1 deg sinusoid on each axis in turn, at 1 Hz (Table 1.1 of
# Ding (2013) lists typical rates of this order), 3 cycles per axis, all analysed (no
# preconditioning: the specification is about the rig's tracking, not the specimen).
# A sine starts at 0 with its peak rate (6.3 mm/s, 6.3 deg/s): a velocity step, no
# position step.
# Timeline: 2 s move, then 6 x (0.5 s pause, 3 s motion, 0.5 s pause): 26 s.
name: spec_sine_1mm_1deg
description: >-
  Specification test: 1 mm (x, y, z) and 1 deg (rx, ry, rz) sinusoids at 1 Hz, one axis at a
  time, 3 analysed cycles each.
start_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # m, rad: offset of the COR from its home pose
move_time: 2.0  # s
preconditioning_cycles: 0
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
