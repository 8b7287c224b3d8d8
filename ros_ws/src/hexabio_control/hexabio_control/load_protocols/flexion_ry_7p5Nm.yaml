# Ding (2013) Table 4.1 test: flexion-extension My (the thesis's "flexion Mx"): +-7.5 N*m sine, the other 5 DOFs fully unconstrained (thesis Fig 4.11).
# Our axes are REP 103 on the specimen (x anterior, y left, z cranial: rx lateral bending,
# ry flexion-extension); the thesis's axis letters differ for the moments. Loads are applied
# to the specimen at its COR (N*m); 0.05 Hz (project choice: the thesis's rates are NF;
# ~1-3 deg/s in the elastic zone, as spine testers use); 3 cycles, the first 2 precondition
# the specimen and the third is analysed (Wilke et al. 1998 via physical-parameters.md).
# A follower load (hexabio load-trial --follower-load N) ramps in during move_time.
kind: joint_load
name: flexion_ry_7p5Nm
description: "flexion-extension My (the thesis's 'flexion Mx'): +-7.5 N*m sine, the other 5 DOFs fully unconstrained (thesis Fig 4.11)"
primary: ry
modes: {ry: load}
move_time: 2.0  # s
preconditioning_cycles: 2
phases:
  - name: flexion_ry
    pause_before: 1.0  # s
    pause_after: 1.0  # s
    cycles: 1
    axes:
      ry: {waveform: sine, amplitude: 7.5, frequency: 0.05}  # N*m, Hz
