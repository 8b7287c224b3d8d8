"""Test protocols: validated YAML descriptions of the motion of a trial at the specimen COR.

Offsets. A protocol commands ``offset`` q = [x, y, z, rx, ry, rz] (m, rad; X-Y-Z fixed angles
as in hexabio_kinematics.transforms), the pose of the specimen centre of rotation (COR) in its
home frame::

    T_base_cor = T_base_cor_home @ pose_from_xyzrpy(q),  T_base_cor_home = T_home @ T_platform_cor

(``cor.CorSetpoint``). During a trial q = start_pose + the waveform of each DOF, added per
coordinate; ``velocity`` is dq/dt (coordinate rates, m/s and rad/s, not a twist).

Timeline (s, t = 0 at the trial start):

- ``[0, move_time)``: quintic move (zero velocity and acceleration at both ends) from the
  initial offset (home, or ``Protocol.with_initial_offset``) to ``start_pose``;
- then each phase in turn: ``pause_before`` (hold at start_pose), its motion, ``pause_after``;
- before 0 the command holds the initial offset, from ``duration`` on it holds start_pose.

All axes of a phase share the phase's motion duration D = (preconditioning_cycles + cycles) * P,
P the longest period among its axes (1 / frequency; ramp_hold: 2 ramp_time + hold_time +
rest_time; hold: duration). An axis with a shorter period repeats its waveform within D;
validation refuses a phase whose axes would not start and end at their start pose (a step in
the command) unless ``ProtocolLimits.max_step`` allows it. Cycle k of a phase spans
[k P, (k + 1) P) of its motion; cycles 0 .. preconditioning_cycles - 1 precondition the
specimen and the rest are *analysed*.

``Protocol.setpoint(t)`` is the 1 kHz path: tables are compiled at load and no pydantic object
is touched when it runs.

Modules, each imported by name (this package re-exports nothing):

- ``waveforms``: the waveform models and their compiled terms (values and rates);
- ``spec``: the document's pydantic models, its validation and the limits it is checked
  against (ProtocolError, ProtocolLimits);
- ``timeline``: the loaded Protocol (timeline, setpoints, batch samples, events), the
  per-step SetpointStream and the trial's events;
- ``files``: protocol documents and files, the shipped protocols (package data under
  hexabio_control/protocols);
- ``cor``: the platform setpoint of a COR offset on a rig (CorSetpoint).
"""
