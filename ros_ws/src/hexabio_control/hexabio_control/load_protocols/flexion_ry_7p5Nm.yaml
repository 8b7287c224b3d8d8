# Flexion-extension (ry, thesis "flexion Mx"): +-7.5 N*m sine, the other five DOFs
# unconstrained (zero load). 3 cycles, the third analysed.
kind: joint_load
name: flexion_ry_7p5Nm
description: Ding (2013) Table 4.1 flexion test, other 5 DOFs fully unconstrained
primary: ry
modes: {ry: load}
move_time: 1.0
preconditioning_cycles: 2
phases:
  - name: flexion
    pause_before: 1.0
    pause_after: 0.5
    cycles: 1
    axes:
      ry: {waveform: sine, amplitude: 7.5, frequency: 0.05}
