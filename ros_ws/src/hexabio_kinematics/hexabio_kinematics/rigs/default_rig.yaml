# hexabio default rig: a 20 kN-class Gough-Stewart biomechanical test rig with a
# non-collocated sensing frame. SI units throughout: m, rad, N, N/m, m/N, rad/(N*m).
#
# The geometry of Ding (2013), thesis Tables 2.1-2.4, is not available; this rig is the
# project's own design with the thesis's architecture (six ballscrew actuator legs, six
# unloaded sensing legs inside them, a specimen on a 6-axis load cell on the platform) and
# its FEA load case (20,000 N axial with the COR 500 mm above the platform). Every value
# below says where it comes from. Frames follow REP 103 (x forward, y left, z up).
name: hexabio-default-20kN
schema_version: 1

actuator_legs:
  # A_i in {O} (thesis Table 2.1 role). Base joint circle r = 0.400 m in the base plane
  # z = 0, joints in pairs centred at 0, 120, 240 deg, +-12 deg apart: a semi-regular 6-6
  # layout (condition number ~2.8 at home), sized for a 0.8 m base plate.
  base_points:
    - [0.391259, -0.083165, 0.0]
    - [0.391259, 0.083165, 0.0]
    - [-0.123607, 0.380423, 0.0]
    - [-0.267652, 0.297258, 0.0]
    - [-0.267652, -0.297258, 0.0]
    - [-0.123607, -0.380423, 0.0]
  # P_i in {Op} (Table 2.2 role). Platform joint circle r = 0.250 m, pairs centred at 60,
  # 180, 300 deg, +-12 deg; leg i joins A_i to the nearer joint of the adjacent pair.
  platform_points:
    - [0.167283, -0.185786, 0.0]
    - [0.167283, 0.185786, 0.0]
    - [0.077254, 0.237764, 0.0]
    - [-0.244537, 0.051978, 0.0]
    - [-0.244537, -0.051978, 0.0]
    - [0.077254, -0.237764, 0.0]
  # Leg length at home is 0.5130 m; a 170 mm stroke ballscrew (+-85 mm about home) gives
  # about +-60 mm and +-15 deg at the COR, beyond the +-6 deg / +-1 mm thesis protocols and
  # a 50 deg FE sweep of the Flinders rig needs a longer stroke (Teh 2018): make it a rig.
  min_length: 0.428
  max_length: 0.598
  # Spherical rod-end / universal joints: +-40 deg about the joint's neutral axis, which is
  # the leg direction at the home pose (legs are 28.7 deg from vertical at home).
  max_base_joint_angle: 0.698
  max_platform_joint_angle: 0.698
  # Axial stiffness of one leg, N/m: series of screw shaft (32 mm, root 27.5 mm, 0.35 m
  # free length: A*E/L = 350 N/um, formula from the WY catalogue, E = 206 GPa), preloaded
  # nut (~600 N/um catalogue less 20 % for real vs catalogue K, Jaffe & Beck 2005: 480),
  # support bearing pair (~500 N/um, typical angular-contact pair) and the two joints
  # (~200 N/um together) plus housing (~1000 N/um): 1/(1/350+1/480+1/500+1/200+1/1000)
  # = 77 N/um.
  axial_stiffness: 7.7e7

sensing_legs:
  # B_i in {O} (Table 2.3 role): unloaded encoder legs inside the actuator legs, on a ring
  # of r = 0.240 m, 30 mm above the base plane, pairs centred at 60, 180, 300 deg +-10 deg.
  base_points:
    - [0.154269, 0.183851, 0.030]
    - [0.082085, 0.225526, 0.030]
    - [-0.236354, 0.041676, 0.030]
    - [-0.236354, -0.041676, 0.030]
    - [0.082085, -0.225526, 0.030]
    - [0.154269, -0.183851, 0.030]
  # E_i in {Op} (Table 2.4 role): on the rim of the specimen-mount hub (r = 0.120 m), 30 mm
  # below the platform plane, pairs centred at 0, 120, 240 deg +-10 deg. Condition number
  # ~3.3 at home; leg length at home 0.4242 m.
  platform_points:
    - [0.118177, 0.020838, -0.030]
    - [-0.041042, 0.112763, -0.030]
    - [-0.077135, 0.091925, -0.030]
    - [-0.077135, -0.091925, -0.030]
    - [-0.041042, -0.112763, -0.030]
    - [0.118177, -0.020838, -0.030]
  # Linear encoders with a longer measuring range than the actuator stroke needs.
  min_length: 0.320
  max_length: 0.530
  max_base_joint_angle: 0.785
  max_platform_joint_angle: 0.785

# Home pose of {Op} in {O}: [x, y, z, rx, ry, rz], m and rad (X-Y-Z fixed angles).
home_pose: [0.0, 0.0, 0.45, 0.0, 0.0, 0.0]

# Distance to singularity: condition number of the Jacobian with its angular columns
# scaled by the platform joint radius (dimensionless). 3x the home value of either set.
max_condition_number: 12.0

frames:
  # Load-cell measuring frame in {Op}: a 6-axis cell (ATI Omega160 class, SI-2500-400: 2500 N
  # shear, 6250 N axial, 400 N*m) on a 20 mm adaptor, 40 mm measuring-face height.
  T_platform_load_cell: [0.0, 0.0, 0.060, 0.0, 0.0, 0.0]
  # Specimen centre of rotation in {Op}: a lumbar FSU potted in 40 mm cups on the load cell:
  # the disc centre sits ~0.15 m above the platform plane. Trials override it per specimen.
  T_platform_cor: [0.0, 0.0, 0.150, 0.0, 0.0, 0.0]

# Structural compliance (the thesis took these from FEA of the top and bottom assemblies;
# here they are estimates from thin-plate formulas, Roark's Formulas for Stress and Strain,
# annular plates, steel E = 206 GPa, G = 79 GPa, nu = 0.3; replace with FEA of a real
# rig). Each is a 6x6 compliance ("diagonal" or full "matrix"), order [x, y, z, rx, ry, rz],
# units m/N and rad/(N*m), referred to the platform origin: in {Op} axes for the platform
# assembly and in {O} axes at the home platform origin for the supporting frame.
structure:
  platform_assembly:
    # Between the actuator joints P_i (r = 0.25 m) and the specimen mount (load-cell bolt
    # circle, r = 0.06 m): ribbed steel platform, 60 mm equivalent plate (D = 4.07e6 N*m).
    # z: F a^2 (3+nu) / (16 pi D (1+nu)); rx, ry: ln(a/b) / (2 pi D (1+nu));
    # x, y: ln(a/b) / (2 pi G t); rz: (1/b^2 - 1/a^2) / (4 pi G t).
    actuator_path:
      diagonal: [4.8e-11, 4.8e-11, 7.8e-10, 4.3e-8, 4.3e-8, 4.4e-9]
    # Between the sensing joints E_i and the specimen mount: the sensing legs end on the
    # rim (r = 0.12 m) of a 100 mm solid steel mount hub (D = 1.89e7 N*m), same formulas.
    sensing_path:
      diagonal: [1.4e-11, 1.4e-11, 3.85e-11, 4.5e-9, 4.5e-9, 2.1e-9]
  supporting_frame:
    # Base assembly between the specimen reaction mount and the actuator base joints A_i
    # (r = 0.40 m, reaction ring r = 0.20 m): 80 mm equivalent ribbed base plate.
    actuator_path:
      diagonal: [1.75e-11, 1.75e-11, 8.4e-10, 8.8e-9, 8.8e-9, 2.4e-10]
    # The sensing base ring carries no leg loads: only the short, thick ring between the
    # reaction mount and the sensing base joints B_i counts (about 1/20 of the above).
    sensing_path:
      diagonal: [1.0e-12, 1.0e-12, 4.0e-11, 4.0e-10, 4.0e-10, 1.2e-11]

# Redundant (7th) preload leg (thesis ch. 3, Fig 3.6): a ballscrew piston, a shock
# absorber and a load cell in series, on the rig's axis from the base centre to a bracket
# 20 mm under the platform centre (inside the sensing legs' cone). In tension it pulls the
# platform down, so the six actuator legs push (+) and never cross their backlash; the
# optimiser (hexabio_preload) sets its force. Project choices, to replace with the real leg:
redundant_leg:
  base_point: [0.0, 0.0, 0.0]         # m, in {O}
  platform_point: [0.0, 0.0, -0.020]  # m, in {Op}
  min_length: 0.33                    # m: 200 mm screw stroke around the home 0.43 m
  max_length: 0.53
  max_base_joint_angle: 0.35          # rad
  max_platform_joint_angle: 0.35
  # N, + pushes the platform away from the base: tension only, so this leg's own screw
  # keeps one sign too (its backlash removed by the same argument).
  force_limits: [-6000.0, -150.0]
  shock_absorber:
    # A motorcycle rear shock: Sharp 1994's rear wheel rate 25.7 kN/m and 1.1 kN*s/m at a
    # motion ratio of 2 give ~100 kN/m and ~4.4 kN*s/m at the shock
    # (physical-parameters.md section 3). Its measured static response was hysteretic
    # (thesis): seal and bushing friction, a +-60 N band (project choice).
    stiffness: 1.0e5
    free_length: 0.25                 # m: a motorcycle rear shock, eye to eye
    damping: 4400.0
    hysteresis_force: 60.0
    max_deflection: 0.06              # m: 6 kN at 100 kN/m
  load_cell:
    full_scale: 10000.0               # N: a 10 kN in-line cell
    noise_std: 2.0                    # N
  masses:
    drive_side: 1.5                   # kg: nut, piston rod, spring seat
    platform_side: 2.5                # kg: shock body, load cell, rod end
