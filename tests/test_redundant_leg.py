"""The redundant leg's model (hexabio_sim.redundant_leg) and its position-based force
control (hexabio_control.redundant_force): statics, hysteresis, and force tracking through
the shock absorber while the platform moves, without crossing the screw's backlash."""
import numpy as np
import pytest

from hexabio_control.redundant_force import RedundantForceController, RedundantForceParams
import hexabio_kinematics as hk
from hexabio_sim.redundant_leg import RedundantLegModel


@pytest.fixture(scope='module')
def leg():
    return hk.default_rig().redundant_leg


def test_at_rest_the_leg_holds_the_configured_force(leg):
    m = RedundantLegModel(leg)
    m.configure(0.43, -800.0)
    x_hold = m.drive_position
    for _ in range(500):
        m.step(1e-3, 0.43, 0.0, x_hold, 0.0)
    assert m.force == pytest.approx(-800.0, abs=1.0)
    assert m.contact_force < 0  # the screw holds the piston back: tension


def test_the_shock_absorber_is_hysteretic(leg):
    """Quasi-static: moving the drive out and back gives two force branches, the band
    twice the hysteresis force."""
    m = RedundantLegModel(leg)
    m.configure(0.43, -800.0)
    x0 = m.drive_position
    up, down = [], []
    for k in range(4000):  # 2 s out by 4 mm, 2 s back, 2 mm/s
        s = k * 1e-3
        x = x0 - 2e-3 * (s if s < 2 else 4 - s)
        m.step(1e-3, 0.43, 0.0, x, -2e-3 if s < 2 else 2e-3)
        (up if s < 2 else down).append((round(x, 5), m.force))
    f_out = dict(up)[round(x0 - 2e-3, 5)]
    f_back = dict(down)[round(x0 - 2e-3, 5)]
    # pulling the piston in (tension rising) vs letting it back: ~2 x 60 N apart
    assert abs(f_out - f_back) == pytest.approx(2 * leg.hysteresis_force, rel=0.25)


def _track(leg, params, seconds=4.0, jitter=0.0, moving=True):
    model = RedundantLegModel(leg)
    ctrl = RedundantForceController(leg, params)
    L0 = 0.43
    model.configure(L0, -800.0)
    t = np.arange(0.0, seconds, 1e-3)
    a = 1e-3 if moving else 0.0
    L = L0 + a * np.sin(2 * np.pi * 0.5 * t)        # the platform moves 1 mm
    Ld = a * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t)
    F_d = -800.0 + (300.0 if moving else 0.0) * np.sin(2 * np.pi * 0.5 * t + 1.0)
    # the optimiser's demand: new every 4 ms, jittering with the load cell's noise
    F_d = np.repeat(F_d[::4], 4)[:len(t)]
    F_d += jitter * np.repeat(np.random.default_rng(3).standard_normal(len(t) // 4 + 1),
                              4)[:len(t)]
    F, contact = np.empty_like(t), np.empty_like(t)
    for k in range(len(t)):
        x_cmd, v_ff = ctrl.update(F_d[k], model.force, L[k], Ld[k])
        model.step(1e-3, L[k], Ld[k], x_cmd, v_ff)
        F[k], contact[k] = model.force, model.contact_force
    steady = t >= 1.0
    if not moving:
        return np.std(F[steady]), contact[steady]
    return np.sqrt(np.mean((F - F_d)[steady] ** 2)), contact[steady]


def test_force_control_tracks_the_demand_through_the_shock_absorber(leg):
    rms, contact = _track(leg, RedundantForceParams())
    # N, on a -800 +- 300 N demand at 0.5 Hz: mostly the demand filter's ~32 ms lag (the
    # deadband of +-60 N, the hysteresis band, adds the rest); measured 30-40 N
    assert rms < 50.0
    assert (contact < 0).all()  # never crosses its own backlash
    rms_open, _ = _track(leg, RedundantForceParams(kp=0.0, ki=0.0))  # spring law alone
    assert rms_open > 1.2 * rms
    print(f'\nredundant force RMS error: {rms:.2f} N closed loop, {rms_open:.1f} N spring '
          f'law alone')


def test_a_jittering_demand_does_not_shake_the_leg(leg):
    """At hold the optimiser's demand jitters by ~1 N (load cell noise); the spring turns
    each newton into 10 um of piston travel and each reversal flips the hysteresis band.
    The shipped filter and deadband keep the leg's force steady; the earlier settings
    (40 Hz filter, damper feed-forward, no deadband) rippled by tens of N."""
    ripple, contact = _track(leg, RedundantForceParams(), jitter=1.0, moving=False)
    old, _ = _track(leg, RedundantForceParams(demand_filter=40.0, damper_feedforward=1.0,
                                              error_deadband=0.0), jitter=1.0, moving=False)
    print(f'\nforce ripple at hold: {ripple:.2f} N RMS (earlier settings {old:.1f} N)')
    assert ripple < 15.0  # measured 0 N here (the band holds the demand), 2 N in the full rig
    assert old > 3 * ripple
    assert (contact < 0).all()


def test_bad_inputs_are_refused(leg):
    ctrl = RedundantForceController(leg)
    with pytest.raises(ValueError, match='force_measured'):
        ctrl.update(-500.0, float('nan'), 0.43, 0.0)
    with pytest.raises(ValueError, match='ki'):
        RedundantForceParams(ki=-1.0)
    x, _ = ctrl.update(-1e6, -500.0, 0.43, 0.0)  # clipped to the leg's force limit
    assert np.isfinite(x)


def test_the_simulated_rig_carries_the_redundant_leg(leg):
    """In SimRig: pulling the redundant leg in preloads the six legs (their forces rise by
    the null-space share), the 6-axis load cell does not see it, the leg's own load cell
    does, and a held rig holds it too."""
    from hexabio_core.hardware import LegCommand, MODE_POSITION
    from hexabio_sim.sim_rig import SimRig
    from hexabio_sim.specimens import load_specimen
    rig = hk.default_rig()
    sim = SimRig(rig, specimen=load_specimen(rig))
    sim.configure()
    s0 = sim.read(0.0, 1e-3)
    assert abs(s0.redundant_force) < 10.0  # unloaded at start (noise 2 N)
    L = hk.inverse_kinematics(rig, rig.T_home)
    ctrl = RedundantForceController(leg)
    for k in range(1500):
        s = sim.read(sim.sim_time, 1e-3)
        x_cmd, v_ff = ctrl.update(-1000.0, s.redundant_force, 0.43, 0.0)
        sim.write(sim.sim_time, 1e-3, LegCommand(
            sim.sim_time, MODE_POSITION, length=L, velocity=np.zeros(6), force=np.zeros(6),
            redundant_mode=MODE_POSITION, redundant_length=x_cmd, redundant_velocity=v_ff,
            redundant_force=0.0))
    s1 = sim.read(sim.sim_time, 1e-3)
    # settles inside the controller's deadband (the hysteresis band) about the demand
    band = leg.hysteresis_force
    assert sim.redundant_leg_force == pytest.approx(-1000.0, abs=band + 15.0)
    assert s1.redundant_force == pytest.approx(-1000.0, abs=band + 20.0)
    # six legs share the 1 kN pull (vertical leg: ~1000 / (6 cos) each, more push)
    rise = s1.actuator_force - s0.actuator_force
    assert (rise > 100.0).all() and (rise < 300.0).all()
    # the load cell sees only the specimen's answer to the legs' compression (~2 um)
    assert np.abs(s1.wrench_load_cell - s0.wrench_load_cell).max() < 30.0
    held_at = sim.read(sim.sim_time, 1e-3).redundant_length
    for _ in range(100):  # commands stop: the watchdog holds every leg
        sim.write(sim.sim_time, 1e-3, None)
    assert sim.status != 0
    assert sim.read(sim.sim_time, 1e-3).redundant_length == pytest.approx(held_at, abs=2e-5)
