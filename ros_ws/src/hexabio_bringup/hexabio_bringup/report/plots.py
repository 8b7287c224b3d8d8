"""Trial report plots (PNG, matplotlib Agg; no pyplot state).

Inputs are SI (m, rad); the plots show mm and deg.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
DISPLAY_UNITS = ('mm', 'mm', 'mm', 'deg', 'deg', 'deg')
DISPLAY_SCALE = np.array([1e3, 1e3, 1e3] + [180.0 / np.pi] * 3)  # SI -> mm, deg


def to_display(q: np.ndarray) -> np.ndarray:
    """Offsets in display units: m and rad -> mm and deg.

    Parameters
    ----------
    q : (N, 6) array_like
        Offsets [x, y, z, rx, ry, rz], m and rad.

    Returns
    -------
    (N, 6) ndarray
        The same in mm and deg.
    """
    return np.asarray(q, dtype=float) * DISPLAY_SCALE


def _figure(title: str):
    fig = Figure(figsize=(11, 12), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(6, 1, sharex=True)
    fig.suptitle(title)
    return fig, axes


def _shade(ax, intervals: Sequence[tuple[float, float]]):
    for k, (t0, t1) in enumerate(intervals):
        ax.axvspan(t0, t1, color='0.9', zorder=0, label='analysed' if k == 0 else None)


def plot_tracking(path: str | Path, t: np.ndarray, command: np.ndarray, measured: np.ndarray,
                  true: tuple[np.ndarray, np.ndarray] | None = None,
                  analysed: Sequence[tuple[float, float]] = (), title: str = '') -> Path:
    """Plot the command against the measured offset, one panel per axis; write a PNG.

    Parameters
    ----------
    path : str or Path
        The PNG file (its directory is made if missing).
    t : (N,) ndarray
        s from the trial start.
    command, measured : (N, 6) ndarray
        The COR offsets commanded (interpolated at the measurement stamps) and measured, m
        and rad.
    true : tuple of ((M,) ndarray, (M, 6) ndarray), optional
        (t_true, offsets) of the ground truth, s and m, rad.
    analysed : sequence of tuple of (float, float), optional
        [t0, t1) intervals to shade, s.
    title : str, optional
        The figure's title (default: 'Tracking: command vs measured (specimen COR)').

    Returns
    -------
    Path
        The file written.
    """
    fig, axes = _figure(title or 'Tracking: command vs measured (specimen COR)')
    c, m = to_display(command), to_display(measured)
    g = (true[0], to_display(true[1])) if true is not None else None
    for j, ax in enumerate(axes):
        _shade(ax, analysed)
        ax.plot(t, c[:, j], lw=1.0, label='command')
        ax.plot(t, m[:, j], lw=0.8, label='measured')
        if g is not None:
            ax.plot(g[0], g[1][:, j], lw=0.8, ls='--', label='true (sim)')
        ax.set_ylabel(f'{AXES[j]} ({DISPLAY_UNITS[j]})')
        ax.grid(True, lw=0.3)
    axes[0].legend(loc='upper right', fontsize='small', ncol=4)
    axes[-1].set_xlabel('time from trial start (s)')
    return _save(fig, path)


def plot_error(path: str | Path, t: np.ndarray, error: np.ndarray,
               true: tuple[np.ndarray, np.ndarray] | None = None,
               analysed: Sequence[tuple[float, float]] = (), title: str = '') -> Path:
    """Plot the tracking error (measured - command), one panel per axis; write a PNG.

    Parameters
    ----------
    path : str or Path
        The PNG file (its directory is made if missing).
    t : (N,) ndarray
        s from the trial start.
    error : (N, 6) ndarray
        Measured - command, m and rad.
    true : tuple of ((M,) ndarray, (M, 6) ndarray), optional
        (t_true, error_true): the ground truth's error against the command, s and m, rad.
    analysed : sequence of tuple of (float, float), optional
        [t0, t1) intervals to shade, s.
    title : str, optional
        The figure's title (default: 'Tracking error (measured - command)').

    Returns
    -------
    Path
        The file written.
    """
    fig, axes = _figure(title or 'Tracking error (measured - command)')
    e = to_display(error)
    g = (true[0], to_display(true[1])) if true is not None else None
    for j, ax in enumerate(axes):
        _shade(ax, analysed)
        ax.plot(t, e[:, j], lw=0.8, label='measured - command')
        if g is not None:
            ax.plot(g[0], g[1][:, j], lw=0.8, ls='--', label='true - command')
        ax.set_ylabel(f'{AXES[j]} ({DISPLAY_UNITS[j]})')
        ax.grid(True, lw=0.3)
    axes[0].legend(loc='upper right', fontsize='small', ncol=3)
    axes[-1].set_xlabel('time from trial start (s)')
    return _save(fig, path)


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path
