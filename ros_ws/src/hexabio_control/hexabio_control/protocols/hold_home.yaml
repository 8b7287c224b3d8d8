# Hold the home pose: the load-frame stiffness test of issue #3 (a large constant load on
# the specimen, e.g. `hexabio trial --external-load 0 0 -20000 0 0 0`, with the collocated
# and the non-collocated loop). 1 s of settling (preconditioning) then 4 s analysed.
name: hold_home
description: >-
  Hold the home pose for 5 s (1 s settling, 4 s analysed): pose error under a static load.
start_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
move_time: 0.0
preconditioning_cycles: 1
phases:
  - name: hold
    cycles: 4
    axes:
      z: {waveform: hold, amplitude: 0.0, duration: 1.0}
