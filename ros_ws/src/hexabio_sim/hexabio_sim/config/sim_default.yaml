# hexabio simulated rig: default parameters of the physics, drives and sensors.
# SI throughout (m, kg, s, N, N*m; rates and bandwidths in Hz). Every value says where it
# comes from: "physical-parameters.md" is /work/shared/reference/physical-parameters.md;
# "project choice" values are reasoned here. The leg geometry, leg axial stiffness and the
# structural compliances come from the rig file, not from here.
schema_version: 1

physics:
  # Integration rate of the compiled step (semi-implicit Euler), also the rate of the
  # drives' inner loops (FPGA). The stiffest mode, the platform rocking on its legs at
  # ~500 Hz, gives omega*dt ~ 0.3 at 10 kHz (stable below 2). Must be >= 5 kHz.
  rate: 10000.0
  # Standard gravity along -z of {O} (REP 103: z up).
  gravity: [0.0, 0.0, -9.80665]

platform:
  # Moving mass: ribbed steel platform (a 0.6 m, 60 mm equivalent plate is 133 kg solid;
  # ribbed ~1/3 of that, ~45 kg) + Omega160-class load cell (~3 kg) + specimen fixture
  # (~3 kg): ~50 kg. Project choice, replace with the CAD mass of a real platform.
  mass: 50.0
  # The load cell and fixture sit above the actuator-joint plane: COM 20 mm above {Op}.
  com: [0.0, 0.0, 0.02]
  # Solid-disc inertia about the COM, r = 0.30 m, h = 0.06 m: Ixx = Iyy = m (3 r^2 + h^2)
  # / 12 = 1.14, Izz = m r^2 / 2 = 2.25 kg m^2.
  inertia_diagonal: [1.14, 1.14, 2.25]

drive:
  # Ballscrew: 32 mm, 5 mm lead (MISUMI offers 5 and 10 mm leads at 25-32 mm,
  # physical-parameters.md section 3); 5 mm gives the force for a 20 kN rig.
  ballscrew_lead: 0.005
  # Ball-screw forward efficiency ~0.9 (typical catalogue value; project choice).
  ballscrew_efficiency: 0.9
  # Yaskawa SGM7J-08A (750 W): J = 1.59e-4 kg m^2, peak 8.36 N m (rated 2.39 N m),
  # physical-parameters.md section 3 (Yaskawa Sigma-7 manual).
  motor_inertia: 1.59e-4
  motor_peak_torque: 8.36
  # Steel screw 32 mm x 0.5 m: m = 7850 * pi * 0.016^2 * 0.5 = 3.16 kg, J = m r^2 / 2 =
  # 4.0e-4 kg m^2 (derived). Reflected at the nut with the motor: J (2 pi / lead)^2 = 883 kg.
  screw_inertia: 4.0e-4
  # Friction at the nut: preloaded nut + support bearings + seals, ~80 N Coulomb and
  # ~2000 N s/m viscous (project choice: ~1 % of the 9.5 kN peak force). Modelled as exact
  # stick-slip (the nut sticks while the net force is below the Coulomb level).
  coulomb_friction: 80.0
  viscous_friction: 2000.0
  # Total dead zone between the nut and the leg's joint centres: ground-screw axial
  # clearance <= 0.008-0.015 mm (MISUMI, physical-parameters.md section 3) plus rod-end
  # play: 20 um. It is what the thesis's redundant preload leg removes (Ding 2014).
  backlash: 2.0e-5
  # Axial damping of an engaged leg (structural, ~5 % of critical on the ~420 Hz heave
  # mode of the 50 kg platform on the 77 N/um legs: c = 2 zeta sqrt(k_z m) / sum(u_z^2)).
  # Project choice.
  leg_damping: 3000.0
  # Velocity PI loop on the motor encoder: 150 Hz bandwidth (Kv = m_eq * 2 pi * 150), the
  # PI zero at a quarter of it (Yaskawa tuning rule: integral time ~ 4 / (2 pi f_v) =
  # 4.2 ms); position loop gain in 1/s about equal to the velocity bandwidth in Hz (same
  # rule). Torque saturates at the motor peak torque. Project choices.
  velocity_loop_bandwidth: 150.0
  velocity_integral_time: 4.2e-3
  position_loop_gain: 150.0
  # Current (torque) loop: a first-order lag of 1 kHz bandwidth (servo drives: 1-3 kHz).
  current_loop_bandwidth: 1000.0
  # Motor encoder: 2^20 counts/rev (Sigma-7 motors carry 24-bit encoders; 20 bits is a
  # conservative figure for the count chain, project choice): 4.77 nm of nut travel.
  encoder_counts_per_rev: 1048576

limits:
  # Commands above these are refused (validate_command). 0.2 m/s = 2400 rpm at 5 mm lead,
  # below the SGM7J's 3000 rpm rated speed.
  max_leg_velocity: 0.2
  # 95 % of the drive's peak axial force, 8.36 N m * 2 pi * 0.9 / 0.005 m = 9455 N.
  max_leg_force: 9000.0
  # Stale-command watchdog: brake and hold after 20 ms without a command (architecture.md).
  watchdog_timeout: 0.02
  # Specimen-protection interlock (SimRig, the FPGA's): the legs brake when the load cell's
  # reading, expressed at the specimen COR, exceeds one of these |fx|, |fy|, |fz| (N), |mx|,
  # |my|, |mz| (N*m). It is the rig's envelope: a trial narrows it for its specimen
  # (params.with_specimen_load_limits). Shear 2 kN and moments 100 N*m: the envelope of a
  # 6-DOF spine tester (Wilke et al. 2016: 10 kN axial, 2 kN shear, 100 N*m; human lumbar
  # segments were tested to 1029 N shear and 95 N*m, J Biomech 1986;19:79,
  # physical-parameters.md sections 1 and 3). Axial 25 kN: this 20 kN rig's design load with
  # 25 % margin, so that the thesis's 20 kN FEA case (hold_home --external-load 0 0 -20000
  # 0 0 0) runs under the default. Measured offline (decoupled and siso), the shipped
  # position protocols reach 126 N shear, 1.0 kN axial and 18 N*m on the linear default
  # specimen and 201 N, 51 N, 1.3 N*m on the wrist; spec_sine_1mm_1deg reaches 166 N,
  # 1.4 kN and 7.6 N*m on the ovine FSU, whose load protocols apply 7.5 N*m (twist_z_6deg
  # on it, 158 N*m against its 1.3 deg at 10 N*m, would trip). The interlock sees only
  # what the cell reads: the Omega160 below clips at 6250 N in z, so with it the axial limit
  # cannot trip (a 20 kN load reads -6250 N); shear and moments are within its range.
  specimen_load: [2000.0, 2000.0, 25000.0, 100.0, 100.0, 100.0]

sensing_encoder:
  # Linear encoders of the unloaded sensing legs: 0.1 um (common resolution of exposed
  # optical linear encoders; project choice). 0 means ideal (tests only).
  resolution: 1.0e-7

load_cell:
  # Omega160-class 6-axis cell read at the 1 kHz loop rate.
  sample_rate: 1000.0
  # 2nd-order Butterworth low-pass, -3 dB at 200 Hz (the cell's DSP filter; the Omega160's
  # real filter figures are NF in physical-parameters.md: project choice).
  bandwidth: 200.0
  filter_order: 2
  # White noise std of the filtered output: 0.3 N and 0.015 N m. NF in the literature
  # (physical-parameters.md: "Omega160 resolution, noise, bandwidth: NF"); project choice,
  # about 1e-4 of full scale.
  force_noise_std: 0.3
  torque_noise_std: 0.015
  # ATI Omega160 SI-2500-400 full scale Fx, Fy, Fz, Tx, Ty, Tz (physical-parameters.md
  # section 3); readings clip here.
  full_scale: [2500.0, 2500.0, 6250.0, 400.0, 400.0, 400.0]

# Seed of the sensor noise generator (numpy default_rng).
seed: 0
