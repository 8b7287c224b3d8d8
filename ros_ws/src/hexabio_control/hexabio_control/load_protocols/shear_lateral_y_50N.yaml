# Ding (2013) Table 4.1 test: lateral shear Fy: +-50 N sine, x and z unconstrained, the rotations held (partially unconstrained, thesis Fig 4.10).
# Our axes are REP 103 on the specimen (x anterior, y left, z cranial: rx lateral bending,
# ry flexion-extension); the thesis's axis letters differ for the moments. Loads are applied
# to the specimen at its COR (N); 0.05 Hz (project choice: the thesis's rates are NF;
# ~1-3 deg/s in the elastic zone, as spine testers use); 3 cycles, the first 2 precondition
# the specimen and the third is analysed (Wilke et al. 1998 via physical-parameters.md).
# A follower load (hexabio load-trial --follower-load N) ramps in during move_time.
kind: joint_load
name: shear_lateral_y_50N
description: "lateral shear Fy: +-50 N sine, x and z unconstrained, the rotations held (partially unconstrained, thesis Fig 4.10)"
primary: y
modes: {y: load, rx: position, ry: position, rz: position}
move_time: 2.0  # s
preconditioning_cycles: 2
phases:
  - name: shear_lateral_y
    pause_before: 1.0  # s
    pause_after: 1.0  # s
    cycles: 1
    axes:
      y: {waveform: sine, amplitude: 50.0, frequency: 0.05}  # N, Hz
