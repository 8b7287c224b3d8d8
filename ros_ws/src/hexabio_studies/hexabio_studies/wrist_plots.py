"""Figures of the wrist study (thesis Figs 5.2 and 5.5 to 5.10), degrees, N and N*m."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ANGLES = ('FE', 'RUD', 'PS')
BONES = ('SCA', 'LUN', 'TRI', 'CAP', 'MET')
DOF = ('Fx (N)', 'Fy (N)', 'Fz (N)', 'Mx (N*m)', 'My (N*m)', 'Mz (N*m)')


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig52(out: Path, average, hammering, scale: float) -> None:
    """Fig 5.2, the hammering input: the in-vivo average and the robot's command.

    A: the in-vivo mean +- SD per angle over the normalised cycle and the scaled input; B:
    the robot input over time. Writes fig5_2_hammering_input.png.

    Parameters
    ----------
    out : Path
        The directory to write to.
    average : hexabio_biomech.invivo.InVivoAverage
        The in-vivo average (mean, sd: (n, 3) rad).
    hammering : hexabio_control.wrist_replay.WristCommand
        The hammering command (t s, angles rad).
    scale : float
        The input's fraction of the average.
    """
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    u = np.linspace(0, 100, len(average.mean))
    for i, name in enumerate(ANGLES):
        m, s = np.degrees(average.mean[:, i]), np.degrees(average.sd[:, i])
        a.plot(u, m, label=f'{name} in vivo')
        a.fill_between(u, m - s, m + s, alpha=0.2)
        a.plot(u, scale * m, '--', label=f'{name} input ({scale:.0%})')
        b.plot(hammering.t, np.degrees(hammering.angles[:, i]), label=name)
    a.set(xlabel='hammering cycle (%)', ylabel='angle (deg)',
          title=f'A: in-vivo mean +- SD ({len(average.subjects)} subjects), robot input')
    b.set(xlabel='time (s)', ylabel='angle (deg)',
          title='B: robot input: positioning, repetitions, pauses')
    a.legend(fontsize=7)
    b.legend(fontsize=7)
    _save(fig, out / 'fig5_2_hammering_input.png')


def _angle_figure(out: Path, rows: list[dict], indices, title: str, name: str) -> None:
    fig, axes = plt.subplots(1, len(indices), figsize=(5.5 * len(indices), 4), squeeze=False)
    per = np.array([np.mean(r['angles_per_repetition'], axis=0) for r in rows])
    cmd = np.mean([np.mean(r['command_per_repetition'], axis=0) for r in rows], axis=0)
    u = np.linspace(0, 100, per.shape[1])
    for ax, i in zip(axes[0], indices):
        m = np.degrees(per[:, :, i].mean(axis=0))
        s = np.degrees(per[:, :, i].std(axis=0, ddof=1)) if len(per) > 1 else 0 * m
        ax.plot(u, np.degrees(cmd[:, i]), 'r-', label='input')
        ax.plot(u, m, 'b-', label=f'in vitro mean ({len(per)} specimens)')
        ax.plot(u, m + s, 'k--', lw=0.8, label='mean +- SD')
        ax.plot(u, m - s, 'k--', lw=0.8)
        ax.set(xlabel='repetition (%)', ylabel=f'{ANGLES[i]} (deg)', title=title)
        ax.legend(fontsize=7)
    _save(fig, out / name)


def fig58(out: Path, load: dict) -> None:
    """Fig 5.8: the load at the wrist COR during hammering, mean +- SD over specimens.

    Writes fig5_8_load_response.png.

    Parameters
    ----------
    out : Path
        The directory to write to.
    load : dict
        wrist_trials.load_response's: mean and sd, (n, 6) over normalised time, N and N*m
        at the COR in COR axes.
    """
    fig, axes = plt.subplots(2, 3, figsize=(12, 6))
    m, s = np.asarray(load['mean']), np.asarray(load['sd'])
    u = np.linspace(0, 100, len(m))
    for j, ax in enumerate(axes.flat):
        ax.plot(u, m[:, j], 'b-', lw=2)
        ax.plot(u, m[:, j] + s[:, j], 'b-', lw=0.6)
        ax.plot(u, m[:, j] - s[:, j], 'b-', lw=0.6)
        ax.set(xlabel='hammering (%)', ylabel=DOF[j])
    fig.suptitle('Fig 5.8: load at the wrist COR during hammering, mean +- SD over specimens')
    _save(fig, out / 'fig5_8_load_response.png')


def carpal_figure(out: Path, summary: dict, title: str, name: str) -> None:
    """Figs 5.9 / 5.10: per angle window, each bone's rotation ratio (mean +- SD) and R^2.

    Parameters
    ----------
    out : Path
        The directory to write to.
    summary : dict
        Per window, wrist_trials.carpal_summary's per bone (ratio_mean, ratio_sd, r2_mean,
        or None: drawn as 0).
    title : str
        The figure's title.
    name : str
        The PNG's file name in out.
    """
    windows = list(summary)
    fig, axes = plt.subplots(1, len(windows), figsize=(3.6 * len(windows), 3.6),
                             squeeze=False)
    for ax, w in zip(axes[0], windows):
        x = np.arange(len(BONES))
        vals = [summary[w].get(b) for b in BONES]
        mean = [v['ratio_mean'] if v else 0.0 for v in vals]
        sd = [v['ratio_sd'] if v else 0.0 for v in vals]
        ax.bar(x, mean, yerr=sd, color='0.7', capsize=3)
        for k, v in enumerate(vals):
            if v:
                ax.text(k, mean[k] / 2, f'{v["r2_mean"]:.2f}', ha='center', fontsize=7)
        ax.set_xticks(x, BONES)
        ax.set(title=w, ylabel='bone / wrist rotation')
    fig.suptitle(title)
    _save(fig, out / name)


def all_figures(out: Path, average, commands: dict, results: dict, report: dict) -> None:
    """Write every figure of the study whose data it has (Figs 5.2 and 5.5 to 5.10).

    Parameters
    ----------
    out : Path
        The directory to write to.
    average : hexabio_biomech.invivo.InVivoAverage
        The in-vivo average.
    commands : dict of str to WristCommand
        The robot inputs per motion (wrist_trials.commands).
    results : dict of str to list of dict
        Per motion, wrist_trials.analyse_trial's result per specimen.
    report : dict
        The study's report (its params, load_response_hammering and carpal).
    """
    if 'hammering' in commands:
        fig52(out, average, commands['hammering'], report['params']['scale'])
    spec = {'fe': ((0,), 'Fig 5.5: FE during flexion-extension', 'fig5_5_fe.png'),
            'rud': ((1,), 'Fig 5.6: RUD during radio-ulnar deviation', 'fig5_6_rud.png'),
            'hammering': ((0, 1), 'Fig 5.7: hammering', 'fig5_7_hammering.png')}
    for motion, rows in results.items():
        if rows:
            _angle_figure(out, rows, *spec[motion])
    if 'load_response_hammering' in report:
        fig58(out, report['load_response_hammering'])
    carpal = report['carpal']
    pure = {w: v for m in ('fe', 'rud') if m in carpal for w, v in carpal[m].items()}
    if pure:
        carpal_figure(out, pure, 'Fig 5.9: carpal / wrist rotation, pure motions (R^2 on bars)',
                      'fig5_9_carpal_pure.png')
    if 'hammering' in carpal:
        carpal_figure(out, carpal['hammering'], 'Fig 5.10: carpal / wrist rotation, hammering',
                      'fig5_10_carpal_hammering.png')
