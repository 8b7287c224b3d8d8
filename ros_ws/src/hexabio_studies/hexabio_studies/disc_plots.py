"""Figures of ``hexabio study disc-cycles`` (PNG, matplotlib Agg; no pyplot state).

Inputs are SI (m, rad, N); the figures show mm, deg and N.
"""
from __future__ import annotations

import math
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

MM = 1e3
DEG = 180.0 / math.pi


def _figure(rows: int, size=(9, 8)):
    fig = Figure(figsize=size, constrained_layout=True)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, 1, squeeze=False)[:, 0]


def _loading(rows: list[dict]) -> tuple[np.ndarray, dict]:
    load = [r for r in rows if r['phase'] == 'loading']
    cycle = np.array([r['cycle'] for r in load], dtype=float)
    cols = {k: np.array([r[k] for r in load], dtype=float) for k in load[0]
            if k not in ('phase', 'cycle')} if load else {}
    return cycle, cols


def plot_creep(path: str | Path, rows: list[dict], creep: dict | None) -> Path:
    """Plot the creep at peak and trough load against the cycle number (Fig 6.6).

    Creep is the shortening since cycle 1, mm, on a log cycle axis: measured (estimator)
    solid, the simulation's truth dashed; the first reload cycle after the rest as open
    markers at the last loading cycle.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    rows : list of dict
        disc_cycles.CycleAnalysis.cycles' rows (z_peak, z_trough, z_true_* in m); at least
        one loading cycle.
    creep : dict or None
        disc_cycles.creep_figures' result: its recovered fraction goes in the title.

    Returns
    -------
    Path
        path.
    """
    cycle, c = _loading(rows)
    fig, (ax,) = _figure(1, (9, 5))
    for side, colour in (('peak', 'C3'), ('trough', 'C0')):
        ax.semilogx(cycle, MM * (c[f'z_{side}'][0] - c[f'z_{side}']), color=colour,
                    label=f'at {side} load')
        ax.semilogx(cycle, MM * (c[f'z_true_{side}'][0] - c[f'z_true_{side}']), '--',
                    color=colour, lw=0.8, label=f'at {side} load, truth')
    reload = [r for r in rows if r['phase'] == 'reload']
    if reload:
        for side, colour in (('peak', 'C3'), ('trough', 'C0')):
            ax.plot([cycle[-1]], [MM * (c[f'z_{side}'][0] - reload[0][f'z_{side}'])], 'o',
                    color=colour, mfc='none',
                    label=f'first cycle after the rest, {side}')
    title = 'Creep under repetitive loading'
    if creep and creep.get('recovery'):
        title += f' (recovered after the rest: ' \
                 f'{100 * creep["recovery"]["recovered_fraction"]:.0f} %)'
    ax.set(xlabel='cycle', ylabel='creep (shortening since cycle 1), mm', title=title)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    return Path(path)


def plot_displacement(path: str | Path, rows: list[dict], snapshots: dict) -> Path:
    """Plot the displacement per cycle and the snapshot cycles' load-displacement loops.

    Axial (mm) and flexion (deg) displacement at peak and trough load per cycle on a log
    cycle axis, and the compression (N) against axial displacement of the snapshot cycles
    (thesis Fig 6.5's per-cycle snapshots).

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    rows : list of dict
        disc_cycles.CycleAnalysis.cycles' rows (z_* in m, ry_* in rad); at least one
        loading cycle.
    snapshots : dict of (str, int) to list of tuple
        disc_cycles.CycleAnalysis.snapshots: per (phase, cycle), samples (cycle fraction, z
        m, ry rad, load z N, load ry N*m).

    Returns
    -------
    Path
        path.
    """
    cycle, c = _loading(rows)
    fig, (az, ary, aloop) = _figure(3, (9, 11))
    for side, colour in (('peak', 'C3'), ('trough', 'C0')):
        az.semilogx(cycle, MM * c[f'z_{side}'], color=colour, label=f'{side} load')
        ary.semilogx(cycle, DEG * c[f'ry_{side}'], color=colour, label=f'{side} load')
    az.set(ylabel='axial z, mm', title='Displacement at peak and trough load per cycle')
    ary.set(xlabel='cycle', ylabel='flexion ry, deg')
    for ax in (az, ary):
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=8)
    for k, ((phase, n), trace) in enumerate(sorted(snapshots.items(),
                                                   key=lambda kv: (kv[0][0] != 'loading',
                                                                   kv[0][1]))):
        a = np.array(trace)
        label = f'cycle {n}' if phase == 'loading' else f'{phase} cycle {n}'
        aloop.plot(MM * a[:, 1], -a[:, 3], color=f'C{k}', lw=1.0, label=label)
    aloop.set(xlabel='axial z, mm', ylabel='compression, N',
              title='Load-displacement loops of single cycles')
    aloop.grid(True, alpha=0.3)
    aloop.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    return Path(path)
