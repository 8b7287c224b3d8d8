# Proximal tibia with an impaction-bone-grafted medial defect (thesis 6.3.1, Fig 6.4), the
# base document of `hexabio study bone-graft`: the treated construct as written, the intact
# group the same bone without its `graft` (hexabio_sim.specimens.tibia.intact_dict). The 6x6 stiffness
# at the COR is derived from beam theory (hexabio_sim/specimens/tibia.py); the thesis's own specimen
# figures are NF. SI units: m, Pa, s; sector angles in degrees.
#
# Mounting: the tibial tray fixture at the plateau on the specimen mount, the distal
# diaphysis potted and fixed. COR: the centre of the plateau surface. Axes: REP 103 on the
# specimen, as the spine files: x anterior, y left, z proximal. For a right tibia medial is
# +y. rx is then varus-valgus, ry flexion-extension, rz internal-external rotation.
schema_version: 1
name: proximal-tibia-ibg
model: tibia_construct
description: >-
  proximal tibia, 140 mm from plateau to pot, with a 30 mm deep medial (uncontained)
  defect reconstructed by impacted morselised graft behind a mesh

materials:
  # Cortical bone, longitudinal: E 17 GPa, G 3.3 GPa (Reilly & Burstein 1975, J Biomech
  # 8:393, human femoral cortical bone; E 17-18 GPa along the axis). Bone is transversely
  # isotropic, so G is not E / 2(1 + nu).
  cortical: {modulus: 17.0e9, shear_modulus: 3.3e9}
  # Proximal tibial cancellous bone, axial: 0.5 GPa. It varies by two orders of magnitude
  # with metaphyseal location (Goldstein et al. 1983, J Biomech 16:965). Ultrasonic axial
  # moduli are 340-3350 MPa and read above mechanical tests (Ashman et al. 1989, J Biomech
  # 22:895, PMID 2693453). 0.5 GPa is a mid value under the condyles. Shear modulus 0.2 GPa:
  # E / 2(1 + nu) with nu 0.25 (project choice).
  cancellous: {modulus: 0.5e9, shear_modulus: 0.2e9}

# Equivalent circular sections, from the plateau (the COR) down to the distal pot. The
# dimensions are project choices for a typical adult tibia (the physical-parameters
# reference has none). Metaphysis: about 70 x 45 mm (ML x AP) below the plateau, 56 mm for
# the same area. It has a thin cortical shell (1-2 mm) around cancellous bone and tapers
# into the shaft about 60 mm below the plateau (a prismatic 60 mm here). Diaphysis:
# mid-shaft about 30 x 25 mm, 28 mm equivalent, cortex about 5 mm, over the canal; 80 mm
# free to the pot (the tibia cut about 180 mm below the plateau, 40 mm potted).
segments:
  - {name: metaphysis, length: 0.060, outer_diameter: 0.056, cortical_thickness: 0.0015,
     core: cancellous}
  - {name: diaphysis, length: 0.080, outer_diameter: 0.028, cortical_thickness: 0.005,
     core: hollow}

# The treatment: a medial condylar defect of revision knee arthroplasty (AORI type 2A,
# one condyle), reconstructed by impaction bone grafting. It reaches 30 mm below the
# plateau, over the medial 120 deg of the section (centred on +y), through the whole core
# radius. It is uncontained: the medial cortical rim is missing and a mesh contains the
# graft. The mesh carries no load in this model.
# Graft modulus 40 MPa: the confined compression modulus of impacted morselised cancellous
# graft is 38.7 MPa (SD 34 %; Giesen, Lamerigts, Verdonschot, Buma, Schreurs, Huiskes,
# "Mechanical characteristics of impacted morsellised bone grafts used in revision of total
# hip arthroplasty", research.tue.nl; goat sternum graft, confined creep tests). That is
# about a tenth of the cancellous bone it replaces. Bavadekar et al. 2001 (Acta Orthop
# Scand 72:470) found the stiffness of impacted graft stops rising after about 30 impactions.
# Shear modulus 15 MPa: E / 2(1 + nu), nu 0.3 (project choice).
graft:
  modulus: 40.0e6
  shear_modulus: 15.0e6
  depth: 0.030
  sector_deg: [30.0, 150.0]
  inner_radius_fraction: 0.0
  uncontained: true

# Damping = damping_time * stiffness. 3 ms: bone's loss tangent is about 0.02 near 1 Hz
# (tan delta = 2 pi f tau; project choice). It also damps the platform's modes on the stiff
# specimen in the simulation.
damping_time: 0.003
preload_wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
