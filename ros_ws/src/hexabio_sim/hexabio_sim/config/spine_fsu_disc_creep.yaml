# The default ovine lumbar FSU (specimen_ovine_lumbar_fsu.yaml, every other number and its
# sources unchanged) with the optional axial poro-viscoelastic branch of hexabio_sim/specimens/spine.py:
# the creep and incomplete recovery of a disc under long repetitive loading (thesis 6.3.2,
# Figs 6.5, 6.6; hexabio study disc-cycles). SI units: m, N, s.
#
# poroelastic: Kelvin elements in series with the axial elastic element (fluid flow out of
# the disc under load, back in at rest). Sources and choices:
# - two-rate creep and recovery: O'Connell et al. 2011 (J Mech Behav Biomed Mater 4:933,
#   human lumbar discs, 1000 N creep for 4 h, 24 h unloaded recovery): a "fast" (nucleus,
#   endplate) and a "slow" (annulus) exponential response, the fast one 10-15 % of the
#   equilibrium displacement; recovery is 3-4x slower than loading. Here every branch
#   recovers 3.5x slower than it creeps (recovery_time_constant = 3.5 time_constant).
# - time constants: the disc's dominant creep time constant is hours (3.6-17 h, van der Veen
#   et al. 2013 J Biomech 46(12), human, 0.8 MPa) and the fast one minutes; a test of
#   1000-3600 cycles at 1 Hz (17-60 min) sees the fast part. Project choice: a discrete
#   spectrum of 10 s, 100 s and 1000 s (three log-spaced Kelvin elements stand in for the
#   broad, stretched-exponential spectrum of disc creep, which a few decades of time cover).
# - compliances (m/N): 0.1, 0.15 and 0.25 mm/kN, 0.5 mm/kN in all: at 1 kN the branches'
#   equilibrium creep, 0.5 mm, is ~60 % of this FSU's elastic compression (0.85 mm at 1 kN;
#   project choice: ovine values NF; human discs creep by about their elastic deformation
#   over hours, and the hours-long part is outside a test of an hour).
#
# The default file's comments:
# Default nonlinear specimen: an ovine lumbar functional spinal unit (FSU) for joint load
# control (issue #5; Ding 2013 ch. 4 tested sheep FSUs). The model is documented in
# hexabio_sim/specimens/spine.py. SI units: m, rad, N, N*m, s. Axes at the specimen COR, REP 103 on
# the specimen: x anterior, y left, z cranial; rx lateral bending, ry flexion (+) /
# extension (-), rz axial rotation. Pairs are [negative direction, positive direction].
# Sources: /work/shared/reference/physical-parameters.md section 1.
#
# Calibration (the elastic element alone, at 10 N*m minus the hysteresis slip load; the
# stiffening length is half the elastic-zone width, so the EZ stiffness triples across it):
# - range of motion at +-10 N*m from Buechler et al. 2021 (ASME J Med Devices 15:011111,
#   ovine lumbar, SpineBot): total LB 11.5 deg, FE 4.5 deg, AR 2.6 deg. LB is split
#   +-5.75 deg, FE 2.5 deg flexion / 2.0 deg extension (project choice: flexion larger, as in
#   human and ovine in-vivo data, Valentin & Licka 2016), AR +-1.3 deg.
# - neutral zone: ovine NZ is NF (Wilke et al. 1997, abstract only); the human NZ/ROM ratio
#   of Yamamoto et al. 1989 (FE 1.4-3.0 of 11-18 deg, LB 1.4-1.8 of 11 deg, AR 0.4-0.7 of
#   3-5 deg: 0.15-0.3) scaled to the ovine ROM, widened to ~0.35 for LB (sheep are laxer in
#   LB: 11.5 deg total). Project choice: LB +-2.0 deg, FE -0.6/+0.8 deg, AR +-0.4 deg.
# - shear and axial: ovine values NF. Shear reaches 0.8 mm at 100 N (final tangent ~190
#   N/mm, near the 53-140 N/mm of human segments under large loads, J Biomech 1986;19:79);
#   compression 0.4 mm at 300 N (final tangent ~1000 N/mm; canine 718-949 N/mm), tension
#   1.0 mm at 300 N.
# - compression stiffening: m = 1 + 1.625 (1 - exp(-Fc / 436 N)) fits x1.71 at 250 N and
#   x2.11 at 500 N (Gardner-Morse & Stokes 2004 J Biomech 37:205); it gives x2.5 at 1200 N
#   (Patwardhan et al. 2003: flexion stiffness ~x2 at 1200 N follower load).
# - viscoelastic branch: 30 % of the elastic-zone stiffness relaxing with 2 s (project
#   choice: the short-term relaxation seen within a test cycle; the disc's creep constants
#   of hours, van der Veen 2013, are outside a 3-cycle test).
# - hysteresis: slip loads 2-3 % of the 10 N*m (N for the forces: 3 % of 100 N shear,
#   ~2 % of 300 N axial), stiffness 10x the NZ stiffness (project choice: the loops of
#   Fig 4.1-type curves are a few tenths of N*m wide).
# - damping: 1 ms times the elastic-zone stiffness (as the linear default specimen; human
#   disc 32-2094 N*s/m axial, Izambert et al. 2003).
# - coupling: lateral bending with axial rotation (y_rx += 0.1 delta_rz: a pure LB moment
#   of 10 N*m couples ~0.22 deg of AR) and flexion with anterior shear (y_x += -0.005 m/rad
#   delta_ry: 0.09 mm of anterior translation per deg of flexion). Project choice: the
#   coupled motions of lumbar segments are ~10-30 % of the primary one.
schema_version: 1
name: ovine-lumbar-fsu-disc-creep
model: spine_fsu
description: ovine lumbar FSU, nonlinear (NZ/EZ, coupling, viscoelastic, hysteresis), with axial fluid-flow creep
axes:
  x:
    neutral_zone: [1.5e-4, 1.5e-4]
    neutral_stiffness: 2.0e+4
    elastic_stiffness: [6.234e+4, 6.234e+4]
    stiffening: [3.25e-4, 3.25e-4]
    transition: 3.0e-5
    damping: 62.3
    viscoelastic: {stiffness: 1.87e+4, time_constant: 2.0}
    hysteresis: {stiffness: 2.0e+5, slip_load: 3.0}
  y:
    neutral_zone: [1.5e-4, 1.5e-4]
    neutral_stiffness: 2.0e+4
    elastic_stiffness: [6.234e+4, 6.234e+4]
    stiffening: [3.25e-4, 3.25e-4]
    transition: 3.0e-5
    damping: 62.3
    viscoelastic: {stiffness: 1.87e+4, time_constant: 2.0}
    hysteresis: {stiffness: 2.0e+5, slip_load: 3.0}
  z:
    neutral_zone: [5.0e-5, 1.0e-4]
    neutral_stiffness: 2.0e+5
    elastic_stiffness: [3.072e+5, 5.278e+4]
    stiffening: [1.75e-4, 4.5e-4]
    transition: 1.0e-5
    damping: 307.0
    viscoelastic: {stiffness: 9.2e+4, time_constant: 2.0}
    hysteresis: {stiffness: 2.0e+6, slip_load: 5.0}
  rx:
    neutral_zone: [0.03491, 0.03491]
    neutral_stiffness: 15.0
    elastic_stiffness: [63.38, 63.38]
    stiffening: [0.03272, 0.03272]
    transition: 0.005236
    damping: 0.0634
    viscoelastic: {stiffness: 19.0, time_constant: 2.0}
    hysteresis: {stiffness: 150.0, slip_load: 0.2}
  ry:
    neutral_zone: [0.01047, 0.01396]
    neutral_stiffness: 60.0
    elastic_stiffness: [156.1, 119.4]
    stiffening: [0.01222, 0.01484]
    transition: 0.002618
    damping: 0.137
    viscoelastic: {stiffness: 41.0, time_constant: 2.0}
    hysteresis: {stiffness: 600.0, slip_load: 0.3}
  rz:
    neutral_zone: [0.006981, 0.006981]
    neutral_stiffness: 150.0
    elastic_stiffness: [200.6, 200.6]
    stiffening: [0.007854, 0.007854]
    transition: 0.001396
    damping: 0.2006
    viscoelastic: {stiffness: 60.2, time_constant: 2.0}
    hysteresis: {stiffness: 1500.0, slip_load: 0.3}
coupling:
  - {axis: rx, to: rz, coefficient: 0.1}
  - {axis: x, to: ry, coefficient: -0.005}
compression_stiffening: {gain: 1.625, force_scale: 436.0}
failure_residual: 0.05
preload_wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
poroelastic:
  branches:
    - {compliance: 1.0e-7, time_constant: 10.0, recovery_time_constant: 35.0}
    - {compliance: 1.5e-7, time_constant: 100.0, recovery_time_constant: 350.0}
    - {compliance: 2.5e-7, time_constant: 1000.0, recovery_time_constant: 3500.0}
