# Default cadaver wrist specimen (human, right arm): forearm potted on the fixed reaction
# mount, hand (MC3) on the moving mount. The model is documented in hexabio_sim/specimens/wrist.py.
# SI units: m, rad, N, N*m, s. Rig COR axes = ISB forearm frame at the wrist centre: X volar,
# Y proximal, Z radial. JCS angles [FE, RUD, PS] (ISB, Wu et al. 2005): flexion +, ulnar
# deviation +, + about the hand's long axis (pronation). Pairs are [negative, positive]:
# FE [extension, flexion], RUD [radial, ulnar], PS [supination, pronation].
# Sources: /work/shared/reference/physical-parameters.md section 2. NF = not found there;
# "choice" = a project choice with the reasoning given.
#
# Passive moments: the file gives each direction's range of motion at reference_moment and
# the stiffness there; wrist.py fits M = k0 t + A (exp(|t| / t_ref) - 1) through both, so
# WristSpecimen.rom_at(2.0) returns range_of_motion exactly (tests/test_wrist_specimen.py).
# - ROM at +-2 N*m: Crisco et al. 2011 (JBJS-Am 93:169): largest ROM 111.5 +- 10.2 deg
#   (towards ulnar-flexion). FE 55 / 55 deg (110 deg total), ulnar 30 / radial 15 deg
#   (choice within the cadaver envelope; ulnar > radial as in every wrist ROM report).
# - end stiffness: Crisco 2011: 0.15 (ulnar-flexion) to 0.40 N*m/deg (radial-flexion) at the
#   ROM ends; RUD stiffer than FE (Formica et al. 2012). FE: extension 0.25, flexion
#   0.20 N*m/deg (choice: extension stiffer, as the in vivo passive moments of Delp et al.
#   1996, 1.2 N*m at 90 deg extension vs 0.5 N*m at 90 deg flexion); RUD: radial 0.40
#   (Crisco's maximum), ulnar 0.25 N*m/deg.
# - PS of the radiocarpal joint (forearm potted: the radius cannot rotate; only the carpus
#   twists on the radius): NF. Choice: +-8 deg at 2 N*m with 0.5 N*m/deg at the ends, stiffer
#   than RUD: the ellipsoidal radiocarpal joint and its palmar/dorsal radiocarpal ligaments
#   admit only a few degrees of axial rotation.
# - neutral stiffness k0: choice, small (the moment is ~0 in a central zone, Delp 1996:
#   ~0 over the central 150 deg of in vivo FE); FE 0.1, RUD 0.2 N*m/rad (0.002-0.004 N*m/deg,
#   1-2 % of the end stiffness), PS 2.0 N*m/rad; it keeps the load-control plant non-singular
#   at neutral.
# - damping: choice, ~1 ms times the end stiffness (as the spine files): tiny at 1 Hz.
schema_version: 1
name: cadaver-wrist-default
model: wrist
description: human cadaver wrist, right arm (nonlinear JCS moments, offset centre, carpal bones)
mount_angles: [0.0, 0.0, 0.0]   # rad [FE, RUD, PS] of the potted hand at the rig neutral
reference_moment: 2.0           # N*m: Crisco 2011's +-2 N*m protocol
angles:
  fe:
    range_of_motion: [0.95993, 0.95993]   # 55 / 55 deg (Crisco 2011, see above)
    end_stiffness: [14.324, 11.459]       # 0.25 / 0.20 N*m/deg
    neutral_stiffness: 0.1
    damping: 0.012
  rud:
    range_of_motion: [0.26180, 0.52360]   # radial 15 / ulnar 30 deg
    end_stiffness: [22.918, 14.324]       # 0.40 / 0.25 N*m/deg
    neutral_stiffness: 0.2
    damping: 0.02
  ps:
    range_of_motion: [0.13963, 0.13963]   # +-8 deg (choice, see above)
    end_stiffness: [28.648, 28.648]       # 0.5 N*m/deg
    neutral_stiffness: 2.0
    damping: 0.03
# The hand's own centre of rotation relative to the rig COR, COR axes: the rig COR is put at
# the nominal centre (capitate head) from landmarks; choice: 2 mm proximal (the FE and RUD
# axes do not meet in one point and pass proximal in the capitate; registration errors of a
# few mm are usual, random_wrist_dict adds +-3 mm).
centre_offset: [0.0, 0.002, 0.0]
# Capsule + cartilage translational stiffness at that centre, neutral axes (NF; choice):
# axial (Y) stiffest, 200 N/mm: ~1 mm of cartilage over ~150-200 mm^2 of radiocarpal contact
# plus the capsule, so 100 N of axial load compresses ~0.5 mm; volar-dorsal (X) and
# radial-ulnar (Z) translation only the capsule and ligaments resist, 50 N/mm (1 mm at 50 N,
# a stable, ligament-intact joint). Linear, and the same in compression and distraction.
translational_stiffness: [5.0e+4, 2.0e+5, 5.0e+4]   # N/m
translational_damping: [50.0, 200.0, 50.0]          # N*s/m: 1 ms x stiffness (choice)
# Carpal bones relative to the radius (ground truth of the bone-pin analysis). Ratios are
# bone rotation per wrist (MC3) rotation; pairs [extension, flexion] and [radial, ulnar].
# Ranges from the literature: FE scaphoid ~0.7-0.9, lunate ~0.5-0.6, triquetrum ~0.6,
# capitate ~0.95-1 (Wolfe et al. 2000 J Hand Surg 25A:860; Moojen et al. 2003); RUD
# proximal row ~0.3-0.5, capitate ~0.9 (Kaufmann et al. 2005; Moojen 2003); none of these
# is in the reference file (NF): the values within the ranges are choices. The scaphoid
# moves more in extension than in flexion (choice after Wolfe 2000).
# fe_per_rud: the proximal row flexes in radial and extends in ulnar deviation (known
# coupling, Moojen 2003, Kaufmann 2005); magnitudes choice: scaphoid 0.6, lunate and
# triquetrum 0.4 rad per rad of RUD. ps_ratio: choice (the carpus follows the hand; the
# proximal row lags by 20 %). fe_quadratic / rud_quadratic: choice, a small nonlinearity
# (|q| 0.05-0.1 /rad: <= 5 deg at 55 deg of FE). MET (third metacarpal) is the wrist
# angle by definition and has no entry.
carpal:
  SCA: {fe_ratio: [0.85, 0.75], rud_ratio: [0.40, 0.35], ps_ratio: 0.8,
        fe_quadratic: -0.05, rud_quadratic: 0.1, fe_per_rud: -0.6}
  LUN: {fe_ratio: [0.55, 0.55], rud_ratio: [0.35, 0.45], ps_ratio: 0.8,
        fe_quadratic: -0.05, rud_quadratic: 0.05, fe_per_rud: -0.4}
  TRI: {fe_ratio: [0.60, 0.60], rud_ratio: [0.35, 0.50], ps_ratio: 0.8,
        fe_quadratic: -0.03, rud_quadratic: 0.05, fe_per_rud: -0.4}
  CAP: {fe_ratio: [0.97, 0.98], rud_ratio: [0.90, 0.92], ps_ratio: 0.95,
        fe_quadratic: 0.0, rud_quadratic: 0.0, fe_per_rud: 0.0}
