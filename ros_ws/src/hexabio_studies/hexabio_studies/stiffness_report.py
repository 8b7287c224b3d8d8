"""Thesis-style stiffness comparison (Table 2.6): non-collocated system vs load frame.

Prints, per axis at the specimen COR, the directional stiffness of the collocated loop
(the load frame: actuator legs + platform + supporting frame) and of the non-collocated
loop (the sensing frame's effective system stiffness), their ratio, and the specimen pose
error of both under the FEA load case (20 kN axial with the COR 0.5 m above the platform,
thesis ch. 2). Writes stiffness_report.json and stiffness.png to --out.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

import numpy as np

from hexabio_kinematics.rig import default_rig, load_rig, RigError
from hexabio_kinematics.stiffness import (
    axis_stiffness,
    compliance_breakdown,
    DESIGNS,
    system_compliance,
)
from hexabio_kinematics.transforms import pose_from_xyzrpy

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
# display units: N/mm for translations, N*m/deg for rotations; um and deg for errors
_K_DISPLAY = np.array([1e-3] * 3 + [np.pi / 180] * 3)
_ERR_DISPLAY = np.array([1e6] * 3 + [180 / np.pi] * 3)


def compute(rig, T_base_platform, wrench_cor) -> dict:
    """Everything the report prints, SI units, as plain lists (JSON-ready).

    Parameters
    ----------
    rig : hexabio_kinematics.rig.Rig
        The rig, its COR (T_platform_cor) the specimen's.
    T_base_platform : (4, 4) array_like
        Pose of platform in base, m.
    wrench_cor : (6,) array_like
        The load case [f; m] at the COR in specimen_cor axes, N and N*m.

    Returns
    -------
    dict
        rig, rig_source, T_base_platform, T_platform_cor, load_case_wrench_cor and, per
        design of hexabio_kinematics.stiffness.DESIGNS, its axis_stiffness (N/m, N*m/rad),
        stiffness_matrix, compliance_matrix (m/N, rad/(N*m)) and pose_error under the load
        case (m, rad), all at the COR in specimen_cor axes; stiffness_ratio per axis
        (non-collocated over collocated); compliance_share_collocated: per part of the
        actuator path (actuator_legs, platform_actuator_path, frame_actuator_path), its
        share of the collocated compliance's diagonal per axis.
    """
    out = {'rig': rig.name, 'rig_source': rig.source,
           'T_base_platform': np.asarray(T_base_platform).tolist(),
           'T_platform_cor': rig.T_platform_cor.tolist(),
           'load_case_wrench_cor': list(map(float, wrench_cor)), 'designs': {}}
    for design in DESIGNS:
        C = system_compliance(rig, T_base_platform, design)
        out['designs'][design] = {
            'axis_stiffness': axis_stiffness(C).tolist(),
            'stiffness_matrix': np.linalg.inv(C).tolist(),
            'compliance_matrix': C.tolist(),
            'pose_error': (C @ wrench_cor).tolist(),
        }
    kc = np.array(out['designs']['collocated']['axis_stiffness'])
    kn = np.array(out['designs']['non_collocated']['axis_stiffness'])
    out['stiffness_ratio'] = dict(zip(AXES, (kn / kc).tolist()))
    parts = compliance_breakdown(rig, T_base_platform)
    out['compliance_share_collocated'] = {
        name: dict(zip(AXES, (np.diag(C) / np.diag(
            system_compliance(rig, T_base_platform, 'collocated'))).tolist()))
        for name, C in parts.items()
        if name in ('actuator_legs', 'platform_actuator_path', 'frame_actuator_path')}
    return out


def format_table(r: dict) -> str:
    """The report as text: stiffness per axis, pose errors and compliance shares.

    Parameters
    ----------
    r : dict
        compute's result.

    Returns
    -------
    str
        The tables, in display units: N/mm and N*m/deg for the stiffness, um and deg for
        the pose errors.
    """
    kc = np.array(r['designs']['collocated']['axis_stiffness']) * _K_DISPLAY
    kn = np.array(r['designs']['non_collocated']['axis_stiffness']) * _K_DISPLAY
    ec = np.array(r['designs']['collocated']['pose_error']) * _ERR_DISPLAY
    en = np.array(r['designs']['non_collocated']['pose_error']) * _ERR_DISPLAY
    cor = np.array(r['T_platform_cor'])[:3, 3]
    lines = [
        f'rig {r["rig"]}; COR at {cor.round(4).tolist()} m in the platform frame',
        'Effective system stiffness (non-collocated, sensing frame) vs load frame stiffness',
        '(collocated, actuator encoders), load along one axis with the other five free.',
        'Units: N/mm (x, y, z), N*m/deg (rx, ry, rz).',
        f'{"axis":>5} {"load frame":>14} {"system":>14} {"ratio":>8}',
    ]
    for i, a in enumerate(AXES):
        lines.append(f'{a:>5} {kc[i]:14.4g} {kn[i]:14.4g} {kn[i] / kc[i]:8.1f}')
    w = r['load_case_wrench_cor']
    lines += ['', f'Specimen pose error under the load case [f; m] = {w} N, N*m at the COR',
              'Units: um (x, y, z), deg (rx, ry, rz).',
              f'{"axis":>5} {"collocated":>14} {"non-colloc.":>14}']
    for i, a in enumerate(AXES):
        lines.append(f'{a:>5} {ec[i]:14.4g} {en[i]:14.4g}')
    share = r['compliance_share_collocated']
    lines += ['', 'Share of the collocated compliance (diagonal), per part:',
              f'{"part":>24} ' + ' '.join(f'{a:>6}' for a in AXES)]
    for part, s in share.items():
        lines.append(f'{part:>24} ' + ' '.join(f'{s[a]:6.2f}' for a in AXES))
    return '\n'.join(lines)


def plot(r: dict, path: Path) -> None:
    """Write the bar chart of the two designs' axis stiffness (log scale) as a PNG.

    Parameters
    ----------
    r : dict
        compute's result.
    path : Path
        The PNG to write; translations in N/mm, rotations in N*m/deg.
    """
    # matplotlib (~0.5 s): on use, only the figures need it
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    x = np.arange(3)
    for ax, sl, unit in ((axs[0], slice(0, 3), 'N/mm'), (axs[1], slice(3, 6), 'N*m/deg')):
        for j, (design, label) in enumerate((('collocated', 'load frame (collocated)'),
                                             ('non_collocated', 'system (non-collocated)'))):
            k = (np.array(r['designs'][design]['axis_stiffness']) * _K_DISPLAY)[sl]
            ax.bar(x + (j - 0.5) * 0.38, k, 0.38, label=label)
        ax.set_xticks(x, AXES[sl])
        ax.set_yscale('log')
        ax.set_ylabel(f'stiffness at COR ({unit})')
        ax.grid(True, axis='y', which='both', alpha=0.3)
    axs[0].legend(fontsize=8)
    fig.suptitle(f'{r["rig"]}: stiffness at the specimen COR')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Print the stiffness report of a rig (``stiffness_report``); optionally write it to --out.

    The COR is put --cor-height above the platform origin (unless --rig-cor) and loaded with
    --axial-load in compression; the platform is at --pose (default: home).

    Parameters
    ----------
    argv : list of str, optional
        The command line (default: sys.argv[1:]).

    Returns
    -------
    int
        0, or 2 when the rig file cannot be loaded (the error goes to stderr).
    """
    p = argparse.ArgumentParser(prog='stiffness_report', description=__doc__.split('\n')[0])
    p.add_argument('--rig', help='rig YAML file (default: the shipped default rig)')
    p.add_argument('--pose', type=float, nargs=6, metavar=('X', 'Y', 'Z', 'RX', 'RY', 'RZ'),
                   help='platform pose in the base frame, m and rad (default: home)')
    p.add_argument('--cor-height', type=float, default=0.5,
                   help='COR height above the platform origin, m (default 0.5, the thesis '
                        'FEA case; "rig" keeps the rig file COR)')
    p.add_argument('--axial-load', type=float, default=20000.0,
                   help='compressive axial load at the COR, N (default 20000)')
    p.add_argument('--out', type=Path, help='directory for stiffness_report.json and .png')
    p.add_argument('--rig-cor', action='store_true', help='use the rig file COR instead')
    args = p.parse_args(argv)
    try:
        rig = load_rig(args.rig) if args.rig else default_rig()
    except RigError as err:
        print(err, file=sys.stderr)
        return 2
    if not args.rig_cor:
        rig = rig.with_cor(pose_from_xyzrpy([0, 0, args.cor_height, 0, 0, 0]))
    T = rig.T_home if args.pose is None else pose_from_xyzrpy(args.pose)
    wrench = np.array([0.0, 0.0, -args.axial_load, 0.0, 0.0, 0.0])
    r = compute(rig, T, wrench)
    print(format_table(r))
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'stiffness_report.json').write_text(json.dumps(r, indent=2))
        plot(r, args.out / 'stiffness.png')
        print(f'\nwrote {args.out / "stiffness_report.json"} and {args.out / "stiffness.png"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
