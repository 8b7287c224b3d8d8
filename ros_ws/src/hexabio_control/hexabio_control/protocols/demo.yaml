# Short demo trial (33 s, move included): shear, bending, a combined twist + compression
# phase with two frequencies, and a ramp-and-hold, each with 1 preconditioning cycle and
# 2 analysed cycles.
# Timeline: 2 s move; shear_x 0.5 + 6 + 0.5; bending_rx 0.5 + 6 + 0.5;
# twist_compression 0.5 + 6 + 0.5; ramp_hold_y 0.5 + 9 + 0.5: 33 s.
name: demo
description: >-
  Demo: x shear, rx bending, rz twist with z compression, y ramp-and-hold; small
  amplitudes at 0.5-1 Hz.
start_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # m, rad: offset of the COR from its home pose
move_time: 2.0  # s
preconditioning_cycles: 1
phases:
  # amplitudes m and rad, frequencies Hz, times s
  - name: shear_x
    pause_before: 0.5
    pause_after: 0.5
    cycles: 2
    axes:
      x: {waveform: haversine, amplitude: 0.001, frequency: 0.5}  # 1 mm
  - name: bending_rx
    pause_before: 0.5
    pause_after: 0.5
    cycles: 2
    axes:
      rx: {waveform: haversine, amplitude: 0.05235987755982988, frequency: 0.5}  # 3 deg
  - name: twist_compression
    pause_before: 0.5
    pause_after: 0.5
    cycles: 2  # of the slowest axis (rz, 2 s); z repeats 6 times in the 6 s
    axes:
      rz: {waveform: triangle, amplitude: 0.03490658503988659, frequency: 0.5}  # 2 deg
      z: {waveform: haversine, amplitude: -0.0003, frequency: 1.0}  # -0.3 mm
  - name: ramp_hold_y
    pause_before: 0.5
    pause_after: 0.5
    cycles: 2
    axes:
      y: {waveform: ramp_hold, amplitude: 0.0005, ramp_time: 1.0, hold_time: 1.0}  # 0.5 mm
