"""Preload analyses of a rig with a redundant leg (thesis ch. 3.5): efficiency, leg forces.

The distribution efficiency over the workspace (their Figs 3.12-3.17) and the leg forces of
the thesis's load cases without preload, with a dead mass and with active preload (Figs
3.18-3.29).

    hexabio preload --out DIR [--rig FILE] [--margin N] [--dead-mass KG]

writes DIR/preload_report.json, efficiency.png and loads_<case>.png.

Preload distribution efficiency (the measure defined here): a redundant-leg tension t adds
t n_i to each ballscrew leg's force (n: the null vector of the structure matrix, scaled to
n7 = -1). The efficiency is eta = min_i(sign n_i) / max_i(sign n_i): 1 when the six legs
share the preload equally, small when one leg gets little of it (that leg then needs a
large tension), <= 0 when some leg gets none or the opposite (no tension can preload it).
It is a property of the geometry at a pose, independent of the loads; computed vectorised
over each axis's sweep about the specimen COR.

Load cases: the thesis's 240 N x / y shear, 1500 N z load, 60 N*m x / y bending and
40 N*m z torsion, each applied as two cycles of a sinusoid (+-, 0.5 Hz) on the platform at
home, the platform and legs under gravity; leg forces every 1 ms from the inverse dynamics
(a) with the six legs alone, (b) with a dead mass on the platform (the method the thesis
compared against) and (c) with the preload optimiser. A sign change of a ballscrew leg's
force is a crossing of its backlash; the goal is zero with active preload.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

import numpy as np

import hexabio_kinematics as hk
from hexabio_preload.dynamics import InverseDynamics, PayloadParams
from hexabio_preload.optimizer import PreloadOptimizer, PreloadParams

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
LOAD_CASES = {'shear_x': [240.0, 0, 0, 0, 0, 0], 'shear_y': [0, 240.0, 0, 0, 0, 0],
              'compression_z': [0, 0, -1500.0, 0, 0, 0], 'bending_x': [0, 0, 0, 60.0, 0, 0],
              'bending_y': [0, 0, 0, 0, 60.0, 0], 'torsion_z': [0, 0, 0, 0, 0, 40.0]}
SWEEP = (0.02, 0.02, 0.02, np.radians(10), np.radians(10), np.radians(10))  # m, rad


def null_vectors(model: InverseDynamics, T: np.ndarray) -> np.ndarray:
    """The null vectors of the structure matrices at N poses, scaled to n7 = -1.

    n is the leg-force pattern that adds no wrench on the platform: a redundant-leg tension
    t adds t n_i to leg i's force (N, + pushes).

    Parameters
    ----------
    model : InverseDynamics
        The leg-space model (its base_points and platform_points, m).
    T : (N, 4, 4) ndarray
        Poses of platform in base, m.

    Returns
    -------
    (N, 7) ndarray
        Per pose, n: the six actuator legs, then the redundant leg (-1), dimensionless.

    Raises
    ------
    numpy.linalg.LinAlgError
        When the six actuator legs' structure matrix is singular at a pose.
    """
    R, p = T[:, :3, :3], T[:, :3, 3]
    r = np.einsum('nij,kj->nki', R, model.platform_points)      # (N, 7, 3)
    d = r + p[:, None, :] - model.base_points[None]
    u = d / np.linalg.norm(d, axis=2, keepdims=True)
    S = np.concatenate((u, np.cross(r, u)), axis=2).transpose(0, 2, 1)  # (N, 6, 7)
    n6 = np.linalg.solve(S[:, :, :6], S[:, :, 6:7])[..., 0]
    return np.concatenate((n6, -np.ones((len(T), 1))), axis=1)


def efficiency(model: InverseDynamics, T: np.ndarray, sign: int = 1) -> np.ndarray:
    """Preload distribution efficiency at N poses (see the module docstring).

    Parameters
    ----------
    model : InverseDynamics
        The leg-space model.
    T : (N, 4, 4) ndarray
        Poses of platform in base, m.
    sign : int, optional
        +1: the six legs are preloaded in compression (they push), -1: in tension
        (PreloadParams.sign).

    Returns
    -------
    (N,) ndarray
        eta = min_i(sign n_i) / max_i(sign n_i) over the six actuator legs, dimensionless:
        1 for an equal share, <= 0 when some leg gets none of the preload.
    """
    sn = sign * null_vectors(model, T)[:, :6]
    return sn.min(axis=1) / sn.max(axis=1)


def axis_sweeps(rig, points: int = 81) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Sweeps of the platform along and about each COR axis from home, SWEEP either side.

    The pose of a sweep is home moved by the offset along (about) one axis of the specimen
    COR (T_home @ T_platform_cor @ offset @ T_platform_cor^-1).

    Parameters
    ----------
    rig : hexabio_kinematics.rig.Rig
        The rig, with a redundant leg.
    points : int, optional
        Poses per sweep, evenly spaced from -SWEEP to +SWEEP (an odd count puts home in
        the middle).

    Returns
    -------
    dict of str to (ndarray, ndarray)
        Per axis name of AXES: the offsets (points,), m or rad, and the platform poses in
        base (points, 4, 4), m; a pose at which an actuator leg or the redundant leg leaves
        its stroke is all NaN.

    Raises
    ------
    AttributeError
        When the rig has no redundant leg.
    """
    out = {}
    T_pc = np.asarray(rig.T_platform_cor)
    T_cp = np.linalg.inv(T_pc)
    r = rig.redundant_leg
    for k, axis in enumerate(AXES):
        q = np.linspace(-SWEEP[k], SWEEP[k], points)
        X = np.zeros((points, 6))
        X[:, k] = q
        T = np.array([rig.T_home @ T_pc @ hk.pose_from_xyzrpy(x) @ T_cp for x in X])
        L = np.linalg.norm(np.einsum('nij,kj->nki', T[:, :3, :3], rig.platform_points)
                           + T[:, None, :3, 3] - rig.base_points[None], axis=2)
        L7 = np.linalg.norm(T[:, :3, :3] @ r.platform_point + T[:, :3, 3] - r.base_point,
                            axis=1)
        lo, hi = rig.actuator_stroke
        ok = np.all((L >= lo) & (L <= hi), axis=1) & (L7 >= r.stroke[0]) & (L7 <= r.stroke[1])
        T[~ok] = np.nan
        out[axis] = (q, T)
    return out


def sign_changes(f: np.ndarray) -> np.ndarray:
    """How often each leg's force changes sign: its crossings of the backlash.

    Parameters
    ----------
    f : (N, legs) ndarray
        Leg forces over N samples, N.

    Returns
    -------
    (legs,) ndarray of int
        Per leg, the consecutive samples of opposite sign (a sample of exactly 0 N breaks
        the pair: it is not counted).
    """
    s = np.sign(f)
    return np.sum(s[1:] * s[:-1] < 0, axis=0)


def load_case(model: InverseDynamics, wrench: np.ndarray, params: PreloadParams,
              dead_mass: float, seconds: float = 4.0, frequency: float = 0.5,
              dt: float = 1e-3) -> dict[str, np.ndarray]:
    """Leg forces over a sinusoidal load case at home: no preload, a dead mass, active.

    The external wrench sin(2 pi frequency t) * wrench is applied on the platform at rest at
    home (under gravity); the defaults make it two cycles.

    Parameters
    ----------
    model : InverseDynamics
        The leg-space model (its rig and gravity).
    wrench : (6,) ndarray
        The load case's amplitude [f; m] on the platform, N and N*m, base axes, about the
        platform origin.
    params : PreloadParams
        The active preload's optimiser parameters.
    dead_mass : float
        The dead mass on the platform, kg (its weight acts at the platform origin; its
        inertia is not modelled).
    seconds : float, optional
        Duration, s.
    frequency : float, optional
        The load's frequency, Hz.
    dt : float, optional
        Sample period, s.

    Returns
    -------
    dict of str to ndarray
        'none', 'dead_mass', 'active': the leg forces (N, 7), N (+ pushes; the six legs,
        then the redundant leg, 0 for none and dead_mass, which solve the six legs alone);
        't': the sample times (N,), s; 'status': the optimiser's status per sample (N,)
        (hexabio_preload.optimizer's OK, INFEASIBLE or INVALID).

    Raises
    ------
    numpy.linalg.LinAlgError
        When the six legs' structure matrix at home is singular.
    """
    rig = model.rig
    t = np.arange(0.0, seconds, dt)
    T = np.asarray(rig.T_home)
    S = model.structure_matrix(T)
    S6 = S[:, :6]
    z = np.zeros(6)
    g = np.asarray(model.gravity)
    dead = np.r_[-dead_mass * g, np.zeros(3)]  # the dead mass's weight, at the origin
    opt = PreloadOptimizer(model, params)
    out = {k: np.zeros((len(t), 7)) for k in ('none', 'dead_mass', 'active')}
    status = np.zeros(len(t), dtype=int)
    for i, ti in enumerate(t):
        w_ext = np.sin(2 * np.pi * frequency * ti) * wrench
        w = model.required_wrench(T, z, z, w_ext)
        out['none'][i, :6] = np.linalg.solve(S6, w)
        out['dead_mass'][i, :6] = np.linalg.solve(S6, w + dead)
        sol = opt.update(T, z, z, w_ext)
        out['active'][i] = sol.forces
        status[i] = sol.status
    out['t'] = t
    out['status'] = status
    return out


def run(rig, params: PreloadParams, dead_mass: float, out_dir: Path,
        plot: bool = True) -> dict:
    """Run the analyses and write DIR/preload_report.json (and the figures).

    Parameters
    ----------
    rig : hexabio_kinematics.rig.Rig
        The rig, with a redundant leg.
    params : PreloadParams
        The preload optimiser's parameters (its sign also that of the efficiency).
    dead_mass : float
        The dead-mass baseline, kg.
    out_dir : Path
        The directory to write to (created if needed).
    plot : bool, optional
        Also write efficiency.png and loads_<case>.png.

    Returns
    -------
    dict
        The report (as written): rig, margin_N, dead_mass_kg; efficiency per axis (the
        sweep's reachable range, m or rad, or None; min, mean and at_home of eta); per
        load case of LOAD_CASES and per kind (none, dead_mass, active) the sign changes per
        ballscrew leg and its least and greatest force, N; for active also the redundant
        leg's force range, N, and the count of samples the optimiser did not solve
        (infeasible_cycles); plots: the figures' file names, when plot.

    Raises
    ------
    hexabio_preload.dynamics.PreloadModelError
        When the rig has no redundant leg.
    OSError
        When out_dir or a file in it cannot be written.
    """
    model = InverseDynamics(rig, PayloadParams())
    report: dict = {'rig': rig.name, 'margin_N': params.margin, 'dead_mass_kg': dead_mass,
                    'efficiency': {}, 'load_cases': {}}
    sweeps = axis_sweeps(rig)
    curves = {}
    for axis, (q, T) in sweeps.items():
        ok = np.isfinite(T[:, 0, 0])
        eta = np.full(len(q), np.nan)
        eta[ok] = efficiency(model, T[ok], params.sign)
        curves[axis] = (q, eta)
        report['efficiency'][axis] = {
            'range': [float(q[ok].min()), float(q[ok].max())] if ok.any() else None,
            'min': float(np.nanmin(eta)), 'mean': float(np.nanmean(eta)),
            'at_home': float(eta[len(q) // 2])}
    series = {}
    for case, w in LOAD_CASES.items():
        r = load_case(model, np.array(w), params, dead_mass)
        series[case] = r
        report['load_cases'][case] = {
            kind: {'sign_changes_per_leg': sign_changes(r[kind][:, :6]).tolist(),
                   'min_leg_force_N': float(r[kind][:, :6].min()),
                   'max_leg_force_N': float(r[kind][:, :6].max())}
            for kind in ('none', 'dead_mass', 'active')}
        act = report['load_cases'][case]['active']
        act['redundant_force_range_N'] = [float(r['active'][:, 6].min()),
                                          float(r['active'][:, 6].max())]
        act['infeasible_cycles'] = int(np.sum(r['status'] != 0))
    out_dir.mkdir(parents=True, exist_ok=True)
    if plot:
        report['plots'] = _plots(curves, series, out_dir)
    (out_dir / 'preload_report.json').write_text(json.dumps(report, indent=2))
    return report


def _plots(curves, series, out_dir: Path) -> list[str]:
    # matplotlib (~0.5 s): on use, only the figures need it
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    files = []
    fig, axes = plt.subplots(2, 3, figsize=(11, 6), sharey=True)
    for ax, axis in zip(axes.ravel(), AXES):
        q, eta = curves[axis]
        ax.plot(q * (1e3 if axis in 'xyz' else 180 / np.pi), eta)
        ax.set_xlabel(f'{axis} ({"mm" if axis in "xyz" else "deg"})')
        ax.grid(True)
    axes[0, 0].set_ylabel('preload distribution efficiency')
    axes[1, 0].set_ylabel('preload distribution efficiency')
    fig.tight_layout()
    fig.savefig(out_dir / 'efficiency.png', dpi=110)
    plt.close(fig)
    files.append('efficiency.png')
    for case, r in series.items():
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), sharey=True)
        for ax, kind in zip(axes, ('none', 'dead_mass', 'active')):
            ax.plot(r['t'], r[kind][:, :6])
            ax.axhline(0.0, color='k', lw=0.8)
            ax.set_title(f'{case}: {kind.replace("_", " ")}')
            ax.set_xlabel('t (s)')
            ax.grid(True)
        axes[0].set_ylabel('leg force (N, + pushes)')
        fig.tight_layout()
        name = f'loads_{case}.png'
        fig.savefig(out_dir / name, dpi=110)
        plt.close(fig)
        files.append(name)
    return files


def main(argv: list[str] | None = None) -> int:
    """``hexabio preload``: run the analyses, print the summary and write the report.

    Parameters
    ----------
    argv : list of str, optional
        The command line after ``hexabio preload`` (default: sys.argv[1:]).

    Returns
    -------
    int
        0, or 2 when the rig or the parameters are invalid or the output cannot be written
        (the error goes to stderr).
    """
    ap = argparse.ArgumentParser(prog='hexabio preload', description=__doc__.split('\n')[0])
    ap.add_argument('--out', required=True, type=Path)
    ap.add_argument('--rig', help='rig YAML file (default: the shipped default rig)')
    ap.add_argument('--margin', type=float, default=PreloadParams().margin,
                    help='backlash-free margin, N')
    ap.add_argument('--dead-mass', type=float, default=150.0,
                    help='dead-mass baseline, kg (default 150: ~1.5 kN, the order of the '
                         'active tension at rest)')
    args = ap.parse_args(argv)
    try:
        rig = hk.load_rig(args.rig) if args.rig else hk.default_rig()
        report = run(rig, PreloadParams(margin=args.margin), args.dead_mass, args.out)
    except (ValueError, OSError) as err:
        print(f'hexabio preload: {err}', file=sys.stderr)
        return 2
    print(f'{"case":<14} {"sign changes: none":>20} {"dead mass":>18} {"active":>14}')
    for case, r in report['load_cases'].items():
        print(f'{case:<14} {sum(r["none"]["sign_changes_per_leg"]):>20} '
              f'{sum(r["dead_mass"]["sign_changes_per_leg"]):>18} '
              f'{sum(r["active"]["sign_changes_per_leg"]):>14}')
    eff = report['efficiency']
    print('efficiency min over the sweep: ' + ', '.join(
        f'{a} {eff[a]["min"]:.2f}' for a in AXES) + f' (at home {eff["x"]["at_home"]:.2f})')
    print(f'report: {args.out / "preload_report.json"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
