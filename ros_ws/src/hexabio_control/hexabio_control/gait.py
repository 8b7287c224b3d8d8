"""A knee's stance-phase gait load profile as a hybrid (position + load) JCS protocol.

Source: the load-controlled knee wear simulator standard ISO 14243-1:2009 (Implants for
surgery - Wear of total knee-joint prostheses - Part 1: loading and displacement parameters
for wear-testing machines with load control), whose curves are derived from in-vivo gait
data. Its extremes are used as published: axial force 168 N (swing) to 2600 N (two stance
peaks), flexion 0 to 58 deg, AP force -265 to +110 N, IE torque -1 to +6 N*m. The key
points in between (``KEY_POINTS``, percent of the gait cycle) are our digitisation of the
curves' shapes, accurate to a few percent of the cycle and of the peak; a lab that tests for
conformity replaces them with the standard's table (``stance_cycle(key_points=...)``).

Signs, as hexabio_biomech.jcs: flexion +; the AP force is the anterior force on the tibia
(+); the IE torque the internal-rotation moment on the tibia (+); the axial force is
compressive, a negative distraction load.

The rig cannot flex a knee to the swing phase's 58 deg (its tilt range is about +-14.5 deg
about home), and the standard's cycle is for a wear machine that can. The protocol is the
stance phase (heel strike to ``stance_end``, 55 % of the cycle by default: flexion 0-22 deg)
followed by a return to the cycle's start under the swing's 168 N, in ``return_fraction`` of
the stance's time (a cubic Hermite segment per DOF that leaves and arrives with the stance's
own rates), so the cycle repeats without a step in a target or in its rate. Time is
stretched by ``time_scale`` (quasi-static: a 1 s gait cycle over 10 s by default, as the
rig's load loop, ~4 Hz, follows).

DOFs: flexion in position; compression (distraction), AP force (anterior_drawer) and IE
torque (internal) in load; medial shift and varus unconstrained (zero load), the knee's own.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.interpolate import PchipInterpolator

# percent of the gait cycle -> value (ISO 14243-1:2009's curves, digitised; see above)
KEY_POINTS: dict[str, tuple[tuple[float, float], ...]] = {
    # deg
    'flexion': ((0, 0.0), (6, 8.0), (13, 16.0), (22, 13.0), (35, 5.0), (40, 4.0),
                (45, 6.0), (52, 14.0), (57, 27.0), (62, 40.0), (72, 58.0), (85, 35.0),
                (100, 0.0)),
    # N, compressive
    'axial_force': ((0, 168.0), (6, 1000.0), (13, 2600.0), (22, 1700.0), (30, 1200.0),
                    (38, 1700.0), (45, 2600.0), (52, 1400.0), (57, 450.0), (62, 168.0),
                    (100, 168.0)),
    # N, anterior force on the tibia
    'ap_force': ((0, 0.0), (6, -180.0), (13, -265.0), (22, -120.0), (30, 20.0), (40, 110.0),
                 (50, 90.0), (57, 30.0), (62, 0.0), (100, 0.0)),
    # N*m, internal-rotation moment on the tibia
    'ie_torque': ((0, 0.0), (6, 1.5), (13, -1.0), (22, 1.0), (35, 4.0), (45, 6.0), (52, 3.5),
                  (57, 1.0), (62, 0.0), (100, 0.0)),
}
SOURCE = ('ISO 14243-1:2009 (load-controlled knee wear simulators), key points digitised '
          'from its curves; extremes as published: axial 168-2600 N, flexion 0-58 deg, AP '
          '-265..+110 N, IE -1..+6 N*m')


def _curve(points) -> PchipInterpolator:
    x, y = np.array(points, dtype=float).T
    return PchipInterpolator(x, y)  # shape-preserving: no overshoot between key points


def _hermite(v0: float, m0: float, v1: float, m1: float, n: int) -> np.ndarray:
    """Return n + 1 samples of the cubic from v0 (slope m0 per unit of the piece) to v1 (m1)."""
    s = np.arange(n + 1) / n
    return ((2 * s ** 3 - 3 * s ** 2 + 1) * v0 + (s ** 3 - 2 * s ** 2 + s) * m0
            + (-2 * s ** 3 + 3 * s ** 2) * v1 + (s ** 3 - s ** 2) * m1)


def stance_cycle(stance_end: float = 55.0, return_fraction: float = 0.35,
                 dt: float = 0.01, time_scale: float = 10.0, gait_cycle: float = 1.0,
                 key_points: dict | None = None, ramp: float = 2.5) -> dict[str, np.ndarray]:
    """One protocol cycle, the stance and the return to its start, sampled every dt s.

    The stance, 0..stance_end % of a gait_cycle-second cycle, lasts
    stance_end / 100 * gait_cycle * time_scale s; the return return_fraction of that.

    Parameters
    ----------
    stance_end : float, optional
        End of the stance, percent of the gait cycle, in (0, 62] (toe-off at ~62 %).
    return_fraction : float, optional
        The return's duration over the stance's, in [0.05, 2].
    dt : float, optional
        Sample period, s (> 0).
    time_scale : float, optional
        The time stretch (> 0).
    gait_cycle : float, optional
        The gait cycle's duration before the stretch, s (> 0).
    key_points : dict, optional
        Percent of the gait cycle -> value per curve, as KEY_POINTS (None: KEY_POINTS).
    ramp : float, optional
        The return's first and last pieces, percent of the gait cycle each; 2 x ramp must
        be shorter than the return.

    Returns
    -------
    dict of str to (N,) ndarray
        't' s, 'percent' of the gait cycle (NaN in the return), 'flexion' rad,
        'axial_force' N (compressive), 'ap_force' N, 'ie_torque' N*m.

    Raises
    ------
    ValueError
        An argument is out of its range.
    """
    if not 0.0 < stance_end <= 62.0:
        raise ValueError(f'stance_end: {stance_end} % must be in (0, 62] (toe-off at ~62 %)')
    if not (0.05 <= return_fraction <= 2.0 and dt > 0 and time_scale > 0 and gait_cycle > 0):
        raise ValueError('return_fraction in [0.05, 2], dt, time_scale and gait_cycle > 0')
    kp = KEY_POINTS if key_points is None else key_points
    curves = {k: _curve(v) for k, v in kp.items()}
    T_stance = stance_end / 100.0 * gait_cycle * time_scale
    T_return = return_fraction * T_stance
    n_s = max(2, int(round(T_stance / dt)))
    n_r = max(2, int(round(T_return / dt)))
    pct = np.linspace(0.0, stance_end, n_s + 1)[:-1]
    out = {k: c(pct) for k, c in curves.items()}
    # the return: from the stance's end to the cycle's start in three cubic Hermite pieces
    # that leave and arrive with the stance's own rates (a step in a target's rate at heel
    # strike is a step in the legs' acceleration: it rang the servo's position loop). The
    # first and last last ``ramp`` percent of the gait cycle: each brings its DOF to rest
    # at a third of its rate times its length beyond the end it joins (the monotone limit:
    # no overshoot within it); the middle joins the two rests with zero rates.
    T_pct = T_stance / stance_end  # s per percent of the gait cycle
    T_ramp = ramp * T_pct
    if not 2 * T_ramp < T_return:
        raise ValueError(f'ramp: 2 x {ramp} % of the cycle must be shorter than the return')
    n_a = max(2, int(round(T_ramp / dt)))
    n_m = max(2, n_r - 2 * n_a)
    for k, c in curves.items():
        d = c.derivative()
        v0, v1 = float(c(stance_end)), float(c(0.0))
        m0, m1 = float(d(stance_end)) / T_pct * T_ramp, float(d(0.0)) / T_pct * T_ramp
        r0, r1 = v0 + m0 / 3.0, v1 - m1 / 3.0
        out[k] = np.concatenate([out[k], _hermite(v0, m0, r0, 0.0, n_a),
                                 _hermite(r0, 0.0, r1, 0.0, n_m)[1:],
                                 _hermite(r1, 0.0, v1, m1, n_a)[1:]])
    n_r = 2 * n_a + n_m  # the return's steps (its samples: n_r + 1, the last the start's)
    out['flexion'] = np.radians(out['flexion'])
    out['percent'] = np.concatenate([pct, np.full(n_r + 1, np.nan)])
    out['t'] = np.arange(n_s + n_r + 1) * (T_stance + T_return) / (n_s + n_r)
    return out


def gait_protocol_dict(cycles: int = 10, name: str = 'knee_gait_stance',
                       move_time: float = 2.0, pause: float = 1.0,
                       preconditioning_cycles: int = 1, **cycle_args: Any) -> dict:
    """The JCS load protocol document of repeated stance cycles (stance_cycle).

    A hexabio_control.joint_load document (``coordinates: jcs``) of
    preconditioning_cycles + cycles repeats of stance_cycle(**cycle_args): ILC learns from
    the first analysed cycle on (the first cycle after a rest, measured: its AP force error
    was 20 N RMS, the next ones' 40-50 N, with the same loop: the joint enters the cycle
    from the return, not from rest). The move ramps the flexion from home to heel strike's
    and the compression to the swing's 168 N (the follower load) in move_time s.

    Parameters
    ----------
    cycles : int, optional
        Analysed cycles.
    name : str, optional
        The protocol's name.
    move_time : float, optional
        The move, s.
    pause : float, optional
        The pause before and after the phase, s.
    preconditioning_cycles : int, optional
        Cycles before the analysed ones.
    **cycle_args
        stance_cycle's arguments.

    Returns
    -------
    dict
        The load protocol document.
    """
    c = stance_cycle(**cycle_args)
    dt = float(c['t'][1] - c['t'][0])
    F0 = float(c['axial_force'][0])

    def table(values, offset=0.0):
        return {'waveform': 'table', 'dt': dt,
                'values': [round(float(v) - float(offset), 9) for v in values]}
    return {
        'schema_version': 1, 'kind': 'joint_load', 'name': name,
        'description': f'stance phase of gait, {SOURCE}; {cycles} cycles of '
                       f'{c["t"][-1]:.2f} s',
        'coordinates': 'jcs', 'primary': 'distraction',
        'modes': {'flexion': 'position', 'distraction': 'load', 'anterior_drawer': 'load',
                  'internal_rotation': 'load'},
        'start': {'flexion': float(c['flexion'][0])},
        'follower_load': F0, 'move_time': move_time,
        'preconditioning_cycles': int(preconditioning_cycles),
        'phases': [{'name': 'stance', 'pause_before': pause, 'pause_after': pause,
                    'cycles': int(cycles), 'axes': {
                        'flexion': table(c['flexion'], c['flexion'][0]),
                        # distraction load = -compression, from the follower's -F0
                        'distraction': table(-c['axial_force'], -F0),
                        'anterior_drawer': table(c['ap_force']),
                        'internal_rotation': table(c['ie_torque'])}}],
    }


def percent_of_cycle(t_phase: np.ndarray, cycle: dict[str, np.ndarray]) -> np.ndarray:
    """Percent of the gait cycle at phase times of a stance_cycle (NaN in the return).

    Parameters
    ----------
    t_phase : ndarray
        Phase times, s.
    cycle : dict of str to ndarray
        A stance_cycle result.

    Returns
    -------
    ndarray
        Percent of the gait cycle at t_phase, NaN in the return.
    """
    t, pct = cycle['t'], cycle['percent']
    stance = np.isfinite(pct)
    t_end = t[stance][-1] + (t[1] - t[0])
    p = np.interp(t_phase, t[stance], pct[stance])
    return np.where((t_phase >= 0) & (t_phase < t_end), p, math.nan)
