# Bending about the x axis (rx): 6 deg haversine (0 -> +6 deg -> 0) at 0.01 Hz.
# Thesis reading: Ding (2013) ch. 2 runs 3 cycles per test and analyses the 3rd, so the
# first 2 precondition the specimen (preconditioning_cycles: 2) and 1 is analysed
# (cycles: 1): 3 cycles in all, preconditioning included.
# Timeline: 2 s move, 1 s pause, 3 x 100 s cycles, 1 s pause: 304 s.
name: bending_x_6deg
description: >-
  Ding (2013) ch. 2 test. Bending about the x axis (rx): 6 deg haversine (0 -> +6 deg -> 0)
  at 0.01 Hz. 3 cycles, the third analysed.
start_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # m, rad: offset of the COR from its home pose
move_time: 2.0  # s
preconditioning_cycles: 2
phases:
  - name: bending_x
    pause_before: 1.0  # s
    pause_after: 1.0  # s
    cycles: 1  # analysed, after the 2 preconditioning cycles
    axes:
      # amplitude 6 deg, frequency Hz
      rx: {waveform: haversine, amplitude: 0.10471975511965978, frequency: 0.01}
