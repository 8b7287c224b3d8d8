# Default specimen: a linear viscoelastic lumbar functional spinal unit (FSU), ovine/human
# lumbar-like, for the simulated rig. SI units: N/m, N*m/rad, N*s/m, N*m*s/rad, N, N*m;
# order [x, y, z, rx, ry, rz] at the specimen COR in specimen_cor axes (REP 103: x anterior,
# y left, z cranial: rx = lateral bending, ry = flexion-extension, rz = axial rotation).
# Sources are /work/shared/reference/physical-parameters.md section 1. A linear model has
# no neutral zone and no preload stiffening (x1.7-2.1 at 250-500 N, Gardner-Morse & Stokes
# 2004): issue #5 adds a nonlinear model behind the same interface.
schema_version: 1
name: lumbar-fsu-linear-default
model: linear

stiffness:
  diagonal:
    # shear x, y: 125 N/mm (human lumbar motion segments 53-140 N/mm under large loads,
    # J Biomech 1986;19:79; ovine shear NF).
    - 1.25e5
    - 1.25e5
    # compression z: 1000 N/mm (ovine NF; canine proxy 718-949 N/mm; human disc dynamic
    # axial 190-3660 N/mm, Izambert et al. 2003).
    - 1.0e6
    # lateral bending rx: 1.7 N*m/deg = 97.4 N*m/rad (ovine LB ROM 11.5 deg over +-10 N*m,
    # Buechler et al. 2021; human L3-S1 LB 5.5-5.7 deg at 10 N*m one side, Yamamoto 1989).
    - 97.4
    # flexion-extension ry: 1.5 N*m/deg = 85.9 N*m/rad (human L4-5 flexion 8.9 deg /
    # extension 5.8 deg at 10 N*m: 1.1 / 1.7 N*m/deg, Yamamoto 1989; ovine FE is stiffer,
    # ROM 4.5 deg over +-10 N*m, Buechler 2021: a human-like, softer choice).
    - 85.9
    # axial rotation rz: 3.0 N*m/deg = 171.9 N*m/rad (canine 1.04-1.72 N*m/deg; human L4-5
    # 2.2 deg at 10 N*m = 4.5 N*m/deg, Yamamoto 1989; ovine AR ROM 2.6 deg, Buechler 2021).
    - 171.9

damping:
  # Stiffness-proportional, time constant 1 ms (project choice): axial 1000 N*s/m, inside
  # the 32-2094 N*s/m of human discs at 5-30 Hz (Izambert et al. 2003); the others scale
  # with their stiffness.
  diagonal: [125.0, 125.0, 1000.0, 0.0974, 0.0859, 0.1719]

# Constant wrench on the platform at the COR, e.g. a follower-load-like axial compression
# (280-1200 N in practice: Rohlmann 2001, Patwardhan 2003) is [0, 0, -600, 0, 0, 0]; the
# thesis's 20 kN stiffness case is [0, 0, -20000, 0, 0, 0]. None by default.
preload_wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
