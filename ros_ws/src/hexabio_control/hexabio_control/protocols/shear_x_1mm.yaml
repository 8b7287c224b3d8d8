# Shear along x: 1 mm haversine (0 -> +1 mm -> 0) at 0.02 Hz.
# Thesis reading: Ding (2013) ch. 2 runs 3 cycles per test and analyses the 3rd, so the
# first 2 precondition the specimen (preconditioning_cycles: 2) and 1 is analysed
# (cycles: 1): 3 cycles in all, preconditioning included.
# Timeline: 2 s move, 1 s pause, 3 x 50 s cycles, 1 s pause: 154 s.
name: shear_x_1mm
description: >-
  Ding (2013) ch. 2 test. Shear along x: 1 mm haversine (0 -> +1 mm -> 0) at 0.02 Hz. 3
  cycles, the third analysed.
start_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # m, rad: offset of the COR from its home pose
move_time: 2.0  # s
preconditioning_cycles: 2
phases:
  - name: shear_x
    pause_before: 1.0  # s
    pause_after: 1.0  # s
    cycles: 1  # analysed, after the 2 preconditioning cycles
    axes:
      # amplitude 1 mm, frequency Hz
      x: {waveform: haversine, amplitude: 0.001, frequency: 0.02}
