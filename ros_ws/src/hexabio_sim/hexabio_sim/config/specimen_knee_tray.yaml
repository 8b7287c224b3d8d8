# Knee with a cementless tibial tray (cruciate-retaining total knee, right): the default
# knee (specimen_knee_default.yaml has its sources) with the ACL resected, the femoral
# component on a dished polyethylene insert, and the tray seated on cancellous bone, for the
# primary-stability study (thesis 6.3.3, Fig 6.7). Choices and sources of the new parts:
# - insert: both compartments dished (concave), sagittal radius 50 mm; femoral component
#   radius 21 mm (CR designs' distal-posterior radii are ~20-25 mm). Contact stiffness 6e7
#   N/m^1.5 (choice): ~0.8 mm of approach at 1.3 kN per compartment, the insert's
#   polyethylene (E ~ 0.7 GPa, ~8 mm) together with the cut bone under the tray, which this
#   model does not hold in series: the construct's axial stiffness is then ~5 MN/m at 2.6
#   kN. With the insert alone (2.5e8, ~0.3 mm) the construct was 1.3e7 N/m and the rig's
#   axial load loop rang at ~11 Hz under the gait profile (measured).
#   Friction 0.02 (serum-lubricated CoCr on UHMWPE, 0.02-0.06 in pin-on-disc tests): with
#   0.05 the regularised Coulomb friction chattered at ~20 Hz under the platform's um of
#   servo jitter and dominated the AP force error (measured: 48 N RMS, 83 % above 15 Hz).
# - tray: 48 x 74 mm footprint (a mid-size tray), insert surface 12 mm above the bone cut.
#   The seat: 2e10 N/m^3 (choice: cancellous bone of the proximal tibia, E ~ 200-500 MPa,
#   as a Winkler foundation of about the tray's own depth of influence, ~15 mm; 2.6 kN then
#   compresses it by ~37 um on average, the tens of um of the micromotion literature), no
#   tensile strength (no ingrowth at primary stability), friction 0.6 on a porous coating
#   (published 0.5-1.0 on trabecular bone).
schema_version: 1
name: cadaver-knee-tray
model: knee
description: cadaver knee with a cementless CR tibial tray, right
side: right
mount_flexion: 0.2094   # rad (12 deg)
home_compression: 5.0   # N
articulation:
  medial:
    condyle_centre: [0.0, 0.022, 0.0]
    condyle_radius: 0.021
    plateau_point: [-0.004, 0.022, 0.0]
    plateau_radius: 0.050
    shape: concave
  lateral:
    condyle_centre: [0.0, -0.022, 0.0]
    condyle_radius: 0.021
    plateau_point: [-0.004, -0.022, 0.0]
    plateau_radius: 0.050
    shape: concave
  contact_stiffness: 6.0e7
  friction: 0.02
ligaments:
  aPCL: {femur: [0.006, 0.010, -0.004], tibia: [-0.022, 0.000, -0.008], stiffness: 9000.0, reference_strain: -0.10}
  pPCL: {femur: [0.000, 0.012, -0.010], tibia: [-0.024, 0.002, -0.012], stiffness: 9000.0, reference_strain: -0.08}
  aMCL: {femur: [0.006, 0.042, 0.004], tibia: [0.010, 0.026, -0.060], stiffness: 2750.0, reference_strain: -0.02}
  iMCL: {femur: [0.002, 0.042, 0.004], tibia: [0.002, 0.028, -0.062], stiffness: 2750.0, reference_strain: 0.02}
  pMCL: {femur: [-0.004, 0.042, 0.004], tibia: [-0.008, 0.030, -0.058], stiffness: 2750.0, reference_strain: 0.04}
  LCL: {femur: [0.000, -0.044, 0.002], tibia: [-0.012, -0.044, -0.040], stiffness: 6000.0, reference_strain: 0.00}
  capsule_medial: {femur: [-0.022, 0.022, 0.008], tibia: [-0.028, 0.024, -0.008], stiffness: 2500.0, reference_strain: 0.04}
  capsule_lateral: {femur: [-0.022, -0.022, 0.008], tibia: [-0.028, -0.024, -0.008], stiffness: 2500.0, reference_strain: 0.04}
ie_stiffness: 8.0          # N*m/rad
screw_home: 0.1745         # rad (10 deg)
screw_home_angle: 0.349    # rad (20 deg)
flexion_stiffness: 1.0     # N*m/rad
damping_time: 0.001        # s
tray:
  half_length: 0.024
  half_width: 0.037
  insert_height: 0.012
  interface_stiffness: 2.0e10
  interface_tension: 0.0
  interface_friction: 0.6
