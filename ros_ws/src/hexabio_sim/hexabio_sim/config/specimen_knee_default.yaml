# Default cadaver knee (human, right): femur potted on the fixed reaction mount, tibia on the
# moving mount. The model is documented in hexabio_sim/specimens/knee.py. SI units: m, rad, N, N*m, s.
# Rig COR axes = the knee's tibial frame: x anterior, y left (medial), z proximal; origin at
# the centre of the plateau at the articular surface. Femoral insertions are given in the
# femoral frame (origin on the flexion axis, the same axes at full extension).
#
# Sources and choices ("choice" = a project choice with its reasoning):
# - condyles: circular about the flexion axis, sagittal radius ~20-22 mm (Eckhoff et al. 2007
#   JBJS-Am 89 Suppl 3); centres +-22 mm from the knee's centre (a ~76 mm wide femur).
# - plateaus: medial concave, lateral convex in the sagittal plane (Kapandji, The Physiology
#   of the Joints vol. 2); radii 70 / 150 mm (choice: shallow, as the menisci-free plateau).
# - contact stiffness: 4e7 N/m^1.5 puts ~1.1 mm of cartilage compression under half of 2.6
#   kN (cartilage 2-3 mm thick per side, ~20 % strain at peak gait load: choice).
# - friction 0.01: cartilage on cartilage 0.005-0.02 (Mow & Ateshian 1997).
# - ligament stiffnesses: of the order of Blankevoort & Huiskes 1991 (J Biomech Eng 113:263)
#   per bundle, N per unit strain; toe strain 0.03 (their eps_l). Insertions: representative
#   (a few mm of published knee models'); reference strains (choice) make the ACL's
#   posterior bundle, the posterior MCL and the capsule taut in extension and the PCL slack,
#   as in every such model, and give this knee laxities within the published ranges at 20
#   deg flexion (tests/test_knee_specimen.py checks them).
# - screw-home: 10 deg of internal rotation, scale 20 deg (Wilson et al. 2000 J Biomech
#   33:465); IE spring 8 N*m/rad (choice: the IE neutral zone is wide, +-15-20 deg at 3 N*m).
# - mount_flexion 12 deg: the rig's tilt about home is limited (+-14.5 deg about the COR's
#   y axis, hexabio spec; the redundant leg's platform joint binds), so a knee potted at 12
#   deg spans -2 to 25 deg of flexion (hexabio_kinematics.workspace, the free DOFs at home):
#   the stance phase of gait to 55 % of the cycle.
schema_version: 1
name: cadaver-knee-default
model: knee
description: human cadaver knee, right (contact, ten ligament bundles, screw-home)
side: right
mount_flexion: 0.2094   # rad (12 deg)
home_compression: 5.0   # N
articulation:
  medial:
    condyle_centre: [0.0, 0.022, 0.0]
    condyle_radius: 0.021
    plateau_point: [-0.004, 0.022, 0.0]
    plateau_radius: 0.070
    shape: concave
  lateral:
    condyle_centre: [0.0, -0.022, 0.0]
    condyle_radius: 0.021
    plateau_point: [-0.004, -0.022, 0.0]
    plateau_radius: 0.150
    shape: convex
  contact_stiffness: 4.0e7
  friction: 0.01
ligaments:
  aACL: {femur: [-0.004, -0.010, 0.004], tibia: [0.014, 0.002, -0.002], stiffness: 5000.0, reference_strain: -0.03}
  pACL: {femur: [-0.010, -0.012, -0.002], tibia: [0.008, -0.002, -0.002], stiffness: 5000.0, reference_strain: 0.05}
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
