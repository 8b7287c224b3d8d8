"""Impaction bone grafting (thesis 6.3.1, Fig 6.4): ``hexabio study bone-graft``.

A group of intact proximal tibiae and a group of tibiae whose medial defect is reconstructed
by impaction bone grafting (``hexabio_sim.specimens.tibia``; the base document
``config/specimen_proximal_tibia_ibg.yaml``, each specimen a random draw with lognormal
scatter of the bone and graft moduli). Every specimen is tested in six loading directions,
one small-amplitude load test each, run by the joint load controller
(``hexabio_bringup.load_trials.run_load_trial``, offline: the graph's cores and delays).

Directions (Fig 6.4 plots six; the thesis's exact set is NF here, so these are the six
degrees of freedom of the plateau): antero-posterior shear (x) and medio-lateral shear (y),
+-100 N; axial compression (z), 0 -> -500 N haversine; varus-valgus (rx), flexion-extension
(ry) and internal-external rotation (rz), +-5 N*m. Each test loads one DOF and holds the
other five in position at neutral. The stiffness measured is then the diagonal term K_ii of
the construct's 6x6 stiffness at the COR, the term a stiffness-matrix test measures (Gardner-
Morse & Stokes 2004 held the other DOFs likewise). The loads are small: a tenth of the
plateau's load in gait or less. They move the construct 10-60 um and 0.2-7 mrad (bending to
a graft construct's torsion), far above the sensing legs' resolution (0.1 um, ~1 urad).
The intact tibia is 5x (axial) to 3000x (torsion) softer than the rig's collocated load
frame and 280x (axial) to 2.4e5x softer than its sensing frame (``hexabio stiffness
--rig-cor``; each run reports these ratios), so the non-collocated measurement holds.

Stiffness (per specimen and direction) is computed only from the recorded bag: the
estimator's measured specimen/wrench (load = minus the wrench on the platform) and
specimen/pose (deformation coordinates, with the rig's fixture deflection added, as
load_trials does). It is the least-squares slope of load on displacement over the whole
analysed cycle. Over a full cycle the viscous load is in quadrature with the displacement
and drops out, so the slope is the storage stiffness. A fit to the loading half reads
about 2 % low at 1 Hz with a 3 ms damping time.

Statistics per direction, each group's stiffness normalised to the intact group's mean:

- the treated mean over the intact mean is a ratio of two independent means, and its
  1 - alpha CI is Fieller's. It takes the intact mean's own uncertainty into account,
  where dividing by it as if known would not, and it needs no linearisation (the delta
  method's interval is symmetric and too narrow at small n). The t quantile takes
  Welch-Satterthwaite degrees of freedom of mean(T) - theta mean(I) at the estimate
  (unequal variances), so the coverage is approximate: 95.6 % over 2000 simulated 4 + 5
  samples (tests/test_bone_graft.py). When the intact mean itself is not clear of zero,
  the interval is unbounded and reported as null.
- the intact group's bar is 1 with the t-interval of its normalised values: its own
  spread, as Fig 6.4 draws it.
- significance: Welch's t-test (scipy.stats.ttest_ind, equal_var=False) on the raw
  stiffnesses, treated against intact, two-sided at alpha. Welch because grafts scatter
  more than bone, so the group variances differ. Not Mann-Whitney: with 3 + 3 specimens
  its smallest two-sided p is 0.1, so it could never find a difference.

Outputs in --out: ``bone_graft.json``, ``bone_graft.txt`` (also printed) and
``fig6_4.png``. Each trial's bag, report.json and plots go under
``specimens/<name>/<direction>/``, with the specimen's document in
``specimens/<name>/specimen.yaml``. Exit status: 0; 1 when a trial is invalid
(hexabio_bringup.report.validity, or its analysed cycle's load fell short of TARGET_REACH of the
target; it is excluded from the statistics and marked, and the reasons are on the last
lines) or could not run; 2 for bad arguments, a bad specimen file, or an
--out that already holds results.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np
import yaml

from hexabio_bringup.report import validity
from hexabio_core.streams import TOPICS

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
LOAD_UNITS = ('N', 'N', 'N', 'N*m', 'N*m', 'N*m')
DISP_UNITS = ('m', 'm', 'm', 'rad', 'rad', 'rad')
STIFFNESS_UNITS = ('N/m', 'N/m', 'N/m', 'N*m/rad', 'N*m/rad', 'N*m/rad')
# direction: (label, waveform, default amplitude: N or N*m on the specimen at the COR)
DIRECTIONS = {
    'x': ('antero-posterior shear', 'sine', 100.0),
    'y': ('medio-lateral shear', 'sine', 100.0),
    'z': ('axial compression', 'haversine', -500.0),
    'rx': ('varus-valgus', 'sine', 5.0),
    'ry': ('flexion-extension', 'sine', 5.0),
    'rz': ('internal-external rotation', 'sine', 5.0),
}
FREQUENCY = 1.0     # Hz: quasi-static for bone (loss tangent ~0.02); short trials
# specimen-to-specimen scatter (CV of lognormal modulus factors, mean 1). Bone: modulus goes
# as apparent density squared, and a ~10 % density CV between donors gives ~20 %. Graft:
# the confined modulus of impacted morselised graft has an SD of 34 % (Giesen et al.,
# config/specimen_proximal_tibia_ibg.yaml).
BONE_CV = 0.20
GRAFT_CV = 0.34
ALPHA = 0.05
RESULTS = ('bone_graft.json', 'bone_graft.txt', 'fig6_4.png', 'specimens')


def bone_load_params():
    """JointLoadParams for bone constructs.

    The defaults span a spinal unit, 10-1000x softer. Here the compliance bounds span tibia
    constructs at 0.1x-10x the beam-theory intact tibia of the shipped file (shear ~2e6 N/m,
    axial ~4e7 N/m, bending ~2e4 and torsion ~2e3 N*m/rad). The start is the stiff end (a
    safe start: a low gain). The motion thresholds of the compliance estimate are near the
    sensing legs' resolution (0.1 um; ~1 urad over the 0.12 m hub), since a 40 ms window
    moves bone by microns only.

    Returns
    -------
    hexabio_control.joint_load.JointLoadParams
        The defaults with compliance_min, compliance_max, compliance_initial (m/N,
        rad/(N*m)), gain_min ((m/s)/N, (rad/s)/(N*m)) and motion_threshold (m, rad) set
        for bone.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_control.joint_load import JointLoadParams
    return JointLoadParams(
        compliance_min=[5e-8, 5e-8, 2.5e-9, 5e-6, 5e-6, 5e-5],
        compliance_max=[5e-6, 5e-6, 2.5e-7, 5e-4, 5e-4, 5e-3],
        compliance_initial=[2e-7, 2e-7, 1e-8, 2e-5, 2e-5, 2e-4],
        gain_min=[1e-8, 1e-8, 1e-9, 1e-6, 1e-6, 1e-6],
        motion_threshold=[2e-7, 2e-7, 2e-7, 2e-6, 2e-6, 2e-6])


def load_protocol(axis: str, amplitude: float, frequency: float = FREQUENCY):
    """The small-amplitude load test of one direction, the other five DOFs held at neutral.

    The DOF is loaded with DIRECTIONS' waveform; one preconditioning cycle, one analysed.

    Parameters
    ----------
    axis : str
        The direction, one of AXES.
    amplitude : float
        The load amplitude on the specimen at the COR, N or N*m (z: negative, compression).
    frequency : float, optional
        Hz.

    Returns
    -------
    hexabio_control.joint_load.LoadProtocol
        The validated protocol.

    Raises
    ------
    hexabio_control.protocol.spec.ProtocolError
        When the amplitude is beyond bone_load_params' load limits.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_control.joint_load import load_protocol_from_dict
    label, waveform, _ = DIRECTIONS[axis]
    doc = {'kind': 'joint_load', 'name': f'bone_graft_{axis}',
           'description': f'{label}: {waveform} {amplitude:g} '
                          f'{LOAD_UNITS[AXES.index(axis)]}, the other DOFs held',
           'primary': axis, 'modes': {a: 'load' if a == axis else 'position' for a in AXES},
           'move_time': 0.2, 'preconditioning_cycles': 1,
           'phases': [{'name': axis, 'pause_before': 0.3, 'pause_after': 0.3, 'cycles': 1,
                       'axes': {axis: {'waveform': waveform, 'amplitude': float(amplitude),
                                       'frequency': float(frequency)}}}]}
    return load_protocol_from_dict(doc, f'bone-graft {axis} test', **_limits())


def _limits() -> dict[str, list[float]]:
    p = bone_load_params()
    return {'load_limit': list(p.load_limit), 'motion_limit': list(p.motion_limit)}


# --- stiffness from the bag ---------------------------------------------------------------

def stiffness_from_bag(bag: Path, lp, T_base_neutral: np.ndarray, rig) -> dict[str, Any]:
    """Stiffness of lp's primary DOF from a recorded trial (module docstring).

    The least-squares slope of the measured load (minus specimen/wrench, at the COR) on the
    measured displacement (specimen/pose's deformation coordinates from neutral, plus the
    fixture deflection) over the analysed cycle.

    Parameters
    ----------
    bag : Path
        The trial's bag.
    lp : hexabio_control.joint_load.LoadProtocol
        The trial's protocol (its primary DOF and analysed cycle).
    T_base_neutral : (4, 4) ndarray
        The specimen's neutral COR pose in base, m.
    rig : hexabio_kinematics.rig.Rig
        The rig (its fixture's sensing-path compliance).

    Returns
    -------
    dict
        stiffness (N/m or N*m/rad), r_squared, samples, and the analysed cycle's
        load_range (N or N*m) and displacement_range (m or rad), each [min, max].

    Raises
    ------
    RuntimeError
        When the analysed cycle has fewer than 10 samples or no displacement range.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.load_trials import fixture_deflection
    from hexabio_bringup.record.bag import read_series
    from hexabio_bringup.report.trial_report import trial_start
    from hexabio_kinematics.transforms import poses_from_xyzrpy
    from hexabio_sim.specimens.base import displacement

    series = read_series(bag, [TOPICS['specimen_wrench'], TOPICS['specimen_pose'],
                               TOPICS['trial_events'], TOPICS['setpoint_pose']])
    t0, _ = trial_start(series)
    wrench, pose = series[TOPICS['specimen_wrench']], series[TOPICS['specimen_pose']]
    t = (wrench['stamp_ns'] - t0) * 1e-9
    load = -np.asarray(wrench['wrench'])  # on the specimen, at the COR
    tp = (pose['stamp_ns'] - t0) * 1e-9
    delta = displacement(T_base_neutral, poses_from_xyzrpy(pose['xyzrpy']))
    delta = np.array([np.interp(t, tp, delta[:, i]) for i in range(6)]).T
    # the sensing hub -> the specimen mount, under the specimen's wrench on the platform
    # (minus the load on it), as load_trials corrects it
    delta = delta + fixture_deflection(rig, -load)
    t_a, t_b = lp.targets.analysed_intervals()[0]
    m = (t >= t_a) & (t < t_b)
    i = lp.primary
    d, L = delta[m, i], load[m, i]
    if len(d) < 10 or np.ptp(d) <= 0:
        raise RuntimeError(f'{bag}: {len(d)} samples of {AXES[i]} in the analysed cycle '
                           f'[{t_a:g}, {t_b:g}) s: nothing to fit')
    dc, Lc = d - d.mean(), L - L.mean()
    k = float(dc @ Lc / (dc @ dc))
    residual = Lc - k * dc
    return {'stiffness': k, 'r_squared': float(1.0 - residual @ residual / (Lc @ Lc)),
            'samples': int(len(d)), 'load_range': [float(L.min()), float(L.max())],
            'displacement_range': [float(d.min()), float(d.max())]}


# a load test is a test of its load: the analysed cycle must reach this much of its target
# (the joint load controller follows a bone within ~1 %; a specimen far softer than its
# compliance bounds is followed too slowly and never gets its load)
TARGET_REACH = 0.8


def load_shortfall(axis: str, amplitude: float, load_range: list[float]) -> str:
    """Why a test's load fell short of its target, '' when it did not.

    The analysed cycle's load must reach TARGET_REACH of the amplitude in each loaded
    direction: both for a sine, the amplitude's sign for a haversine.

    Parameters
    ----------
    axis : str
        The direction, one of AXES.
    amplitude : float
        The test's amplitude, N or N*m.
    load_range : list of float
        [min, max] of the analysed cycle's measured load, N or N*m.

    Returns
    -------
    str
        '' when the load reached its target, else the reason.
    """
    lo, hi = load_range
    sine = DIRECTIONS[axis][1] == 'sine'
    reach = min(hi, -lo) if sine else (hi if amplitude > 0 else -lo)
    if reach >= TARGET_REACH * abs(amplitude):
        return ''
    unit = LOAD_UNITS[AXES.index(axis)]
    return (f'the {axis} load reached {reach:.4g} {unit} of its {abs(amplitude):g} {unit} '
            f'target (less than {100 * TARGET_REACH:g} %): not the test asked for')


# --- statistics ---------------------------------------------------------------------------

def fieller_ratio_ci(treated: np.ndarray, intact: np.ndarray,
                     alpha: float) -> tuple[float, float] | None:
    """Fieller's 1 - alpha CI of mean(treated) / mean(intact) for independent samples.

    The t quantile takes the Welch-Satterthwaite degrees of freedom at the estimate (module
    docstring).

    Parameters
    ----------
    treated, intact : ndarray
        The two samples (two or more values each), in one unit.
    alpha : float
        1 - the confidence level.

    Returns
    -------
    tuple of (float, float) or None
        (low, high); (ratio, ratio) when both samples have no spread; None when the
        interval is unbounded (the intact mean not clear of zero).
    """
    # scipy.stats (~1 s): on use, so that --help stays fast
    from scipy.stats import t as student_t
    a_, b_ = np.asarray(treated, dtype=float), np.asarray(intact, dtype=float)
    mT, mI = a_.mean(), b_.mean()
    vT, vI = a_.var(ddof=1) / len(a_), b_.var(ddof=1) / len(b_)
    theta = mT / mI
    v = vT + theta ** 2 * vI
    if v == 0.0:
        return theta, theta
    df = v ** 2 / (vT ** 2 / (len(a_) - 1) + theta ** 4 * vI ** 2 / (len(b_) - 1))
    q = float(student_t.ppf(1.0 - alpha / 2, df))
    a = mI ** 2 - q ** 2 * vI
    if a <= 0.0:
        return None
    b, c = -2.0 * mT * mI, mT ** 2 - q ** 2 * vT
    root = math.sqrt(b * b - 4.0 * a * c)
    return (-b - root) / (2.0 * a), (-b + root) / (2.0 * a)


def direction_summary(intact: np.ndarray, treated: np.ndarray, alpha: float) -> dict[str, Any]:
    """Normalised means, CIs and Welch's test of one direction (module docstring).

    Parameters
    ----------
    intact, treated : ndarray
        The groups' stiffnesses, in any one unit, two or more each.
    alpha : float
        Significance level, and 1 - the CIs' level.

    Returns
    -------
    dict
        intact_mean, treated_mean, intact_sd, treated_sd (the unit of the input);
        normalised_mean and ci per group (over the intact mean; the treated CI Fieller's,
        None when unbounded); p_value (Welch's, None when not finite) and significant.

    Raises
    ------
    ValueError
        When a group has fewer than two values.
    """
    # scipy.stats (~1 s): on use, so that --help stays fast
    from scipy.stats import t as student_t
    from scipy.stats import ttest_ind
    kI, kT = np.asarray(intact, dtype=float), np.asarray(treated, dtype=float)
    if len(kI) < 2 or len(kT) < 2:
        raise ValueError(f'two specimens per group or more are needed, got {len(kI)} intact '
                         f'and {len(kT)} treated')
    mI = kI.mean()
    half = float(student_t.ppf(1 - alpha / 2, len(kI) - 1) * kI.std(ddof=1)
                 / (mI * math.sqrt(len(kI))))
    ci = fieller_ratio_ci(kT, kI, alpha)
    p = float(ttest_ind(kT, kI, equal_var=False).pvalue)
    return {
        'intact_mean': float(mI), 'treated_mean': float(kT.mean()),
        'intact_sd': float(kI.std(ddof=1)), 'treated_sd': float(kT.std(ddof=1)),
        'normalised_mean': {'intact': 1.0, 'treated': float(kT.mean() / mI)},
        'ci': {'intact': [1.0 - half, 1.0 + half],
               'treated': None if ci is None else [float(ci[0]), float(ci[1])]},
        'p_value': p if math.isfinite(p) else None,
        'significant': bool(math.isfinite(p) and p < alpha),
    }


# --- tables and figure --------------------------------------------------------------------

def format_table(result: dict[str, Any]) -> str:
    """bone_graft.txt: one line per direction, then the rig's ratios and the invalid trials.

    Parameters
    ----------
    result : dict
        run_study's result.

    Returns
    -------
    str
        The table: per direction the intact mean and units, the normalised means with
        their CIs, p and the model's ratio.
    """
    alpha = result['parameters']['alpha']
    level = f'{100 * (1 - alpha):g} %'
    n = result['parameters']
    lines = [f'Fig 6.4: stiffness per direction, normalised to the intact group\'s mean '
             f'({n["n_intact"]} intact, {n["n_treated"]} treated), mean ({level} CI)',
             f'* p < {alpha:g}, Welch\'s t-test; treated CI: Fieller; model: the specimen '
             f'files\' own ratio (nominal, no scatter; not a measurement)']
    head = (f'{"direction":31s} {"intact mean":>12s} {"units":>8s} {"intact":>21s} '
            f'{"treated":>22s} {"p":>8s} {"model":>6s}')
    lines += [head, '-' * len(head)]
    for a, s in result['summary'].items():
        label = f'{a:3s}{DIRECTIONS[a][0]}'
        if s.get('error'):
            lines.append(f'{label:31s} {s["error"]}')
            continue

        def cell(mean, ci, star=''):
            inner = 'unbounded' if ci is None else f'{ci[0]:.3f}-{ci[1]:.3f}'
            return f'{mean:.3f}{star} ({inner})'
        star = '*' if s['significant'] else ' '
        p = '-' if s['p_value'] is None else f'{s["p_value"]:.2g}'
        lines.append(f'{label:31s} {s["intact_mean"]:12.4g} {s["units"]:>8s} '
                     f'{cell(1.0, s["ci"]["intact"]) + " ":>21s} '
                     f'{cell(s["normalised_mean"]["treated"], s["ci"]["treated"], star):>22s} '
                     f'{p:>8s} {s["model_ratio"]:6.3f}')
    ratios = [f'{a} {s["rig_over_intact"]["collocated"]:.3g}x / '
              f'{s["rig_over_intact"]["non_collocated"]:.3g}x'
              for a, s in result['summary'].items() if 'rig_over_intact' in s]
    if ratios:
        lines.append("the rig's own stiffness over the intact mean (load frame / sensing "
                     'frame): ' + ', '.join(ratios))
    bad = [t for sp in result['specimens'] for t in sp['trials'].values()
           if t.get('invalid_reasons')]
    if bad:
        lines.append(f'{len(bad)} invalid trial{"s" if len(bad) > 1 else ""} left out of the '
                     'statistics: ' + '; '.join(f'{t["label"]}: {"; ".join(t["invalid_reasons"])}'
                                               for t in bad))
    return '\n'.join(lines)


def plot_fig6_4(result: dict[str, Any], path: Path) -> None:
    """Thesis Fig 6.4: the normalised means' bars with CI whiskers, the specimens as dots.

    A * marks a significant difference; the directions without statistics are left out.

    Parameters
    ----------
    result : dict
        run_study's result.
    path : Path
        The PNG to write.
    """
    # matplotlib (~0.5 s): on use, only the figures need it
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    axes = [a for a, s in result['summary'].items() if not s.get('error')]
    fig = Figure(figsize=(max(6.0, 1.4 * len(axes) + 2), 4.8), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    w = 0.36
    rng = np.random.default_rng(0)  # the dots' jitter only
    top = 1.0
    for k, a in enumerate(axes):
        s = result['summary'][a]
        for j, (group, colour) in enumerate((('intact', '0.75'), ('treated', 'tab:blue'))):
            x = k + (j - 0.5) * w
            mean, ci = s['normalised_mean'][group], s['ci'][group]
            err = None if ci is None else [[mean - ci[0]], [ci[1] - mean]]
            ax.bar(x, mean, w, color=colour, edgecolor='k', lw=0.6, yerr=err, capsize=4,
                   label=group if k == 0 else None)
            vals = [sp['trials'][a]['stiffness'] / s['intact_mean']
                    for sp in result['specimens'] if sp['group'] == group
                    and a in sp['trials'] and sp['trials'][a].get('valid')]
            ax.plot(x + rng.uniform(-0.08, 0.08, len(vals)), vals, 'o', ms=3, color='k',
                    alpha=0.6)
            top = max([top, mean, *vals] + ([] if ci is None else [ci[1]]))
            if group == 'treated' and s['significant']:
                ax.text(x, (ci[1] if ci else mean) + 0.03, '*', ha='center', va='bottom',
                        fontsize=16)
    ax.set_xticks(range(len(axes)))
    ax.set_xticklabels([f'{a}\n{DIRECTIONS[a][0]}' for a in axes], fontsize='small')
    ax.set_ylabel('stiffness / intact mean')
    ax.set_ylim(0.0, 1.15 * top + 0.1)
    ax.axhline(1.0, color='k', lw=0.5, ls=':')
    alpha = result['parameters']['alpha']
    ax.set_title(f'Mean ({100 * (1 - alpha):g} % CI) stiffness normalised to the intact '
                 f'tibia; * p < {alpha:g} (Welch)', fontsize='medium')
    ax.legend(fontsize='small', loc='upper right')
    fig.savefig(path, dpi=110)


# --- the study ----------------------------------------------------------------------------

def draw_specimens(base: dict, n_intact: int, n_treated: int, seed: int, bone_cv: float,
                   graft_cv: float) -> list[tuple[str, dict]]:
    """Draw the specimens' documents: the intact ones first, then the treated.

    Parameters
    ----------
    base : dict
        A tibia_construct document with a graft.
    n_intact, n_treated : int
        The groups' sizes.
    seed : int
        Seed of the draws.
    bone_cv, graft_cv : float
        CVs of the bone and graft moduli between specimens
        (hexabio_sim.specimens.tibia.random_tibia_dict).

    Returns
    -------
    list of (str, dict)
        (group, document) per specimen, named GROUP-NN.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_sim.specimens.tibia import random_tibia_dict
    rng = np.random.default_rng(seed)
    out = []
    for group, n in (('intact', n_intact), ('treated', n_treated)):
        for k in range(n):
            out.append((group, random_tibia_dict(base, rng, group == 'treated', bone_cv,
                                                 graft_cv, f'{group}-{k + 1:02d}')))
    return out


def _amplitudes(text: str | None, axes: list[str]) -> dict[str, float]:
    amp = {a: DIRECTIONS[a][2] for a in axes}
    for item in (text or '').split(','):
        if not item.strip():
            continue
        key, sep, value = item.partition('=')
        key = key.strip()
        if not sep or key not in DIRECTIONS:
            raise ValueError(f'--amplitude: {item.strip()!r} must be AXIS=VALUE with AXIS one '
                             f'of {", ".join(AXES)}')
        try:
            v = float(value)
        except ValueError:
            raise ValueError(f'--amplitude: {key}={value.strip()!r} is not a number') from None
        if not (math.isfinite(v) and v != 0.0):
            raise ValueError(f'--amplitude: {key} must be a non-zero finite load, got {v:g}')
        if key not in amp:
            raise ValueError(f'--amplitude: {key} is not among --directions')
        if key == 'z' and v > 0:
            raise ValueError(f'--amplitude: z={v:g} N: the axial test compresses the plateau, '
                             'a negative z load')
        amp[key] = v
    return amp


def build_parser() -> argparse.ArgumentParser:
    """The ``hexabio study bone-graft`` parser.

    Returns
    -------
    argparse.ArgumentParser
        Its options: --n-intact, --n-treated, --out (required), --seed, --alpha,
        --specimen-file, --directions, --amplitude (N, N*m), --frequency (Hz), --bone-cv
        and --graft-cv.
    """
    p = argparse.ArgumentParser(
        prog='hexabio study bone-graft',
        description='Thesis Fig 6.4: stiffness of impaction-bone-grafted tibiae against '
                    'intact ones, six small-amplitude load tests per specimen (offline).',
        epilog='Exit status: 1 when a trial is invalid or could not run (the reasons on the '
               'last lines); 2 for bad arguments or an --out that holds results.')
    p.add_argument('--n-intact', type=int, default=5, help='intact specimens (default 5)')
    p.add_argument('--n-treated', type=int, default=5, help='treated specimens (default 5)')
    p.add_argument('--out', required=True, type=Path)
    p.add_argument('--seed', type=int, default=1, help='specimen draws (default 1)')
    p.add_argument('--alpha', type=float, default=ALPHA,
                   help=f'significance level and 1 - CI level (default {ALPHA})')
    p.add_argument('--specimen-file', type=Path,
                   help='tibia_construct YAML with a graft (default: the shipped '
                        'specimen_proximal_tibia_ibg.yaml); intact = the same without graft')
    p.add_argument('--directions', default=','.join(AXES),
                   help='comma-separated subset of x,y,z,rx,ry,rz (default all six)')
    p.add_argument('--amplitude', metavar='AXIS=LOAD,...',
                   help='load amplitudes, N or N*m, e.g. "z=-800,rz=3" (defaults: '
                        + ', '.join(f'{a}={v[2]:g}' for a, v in DIRECTIONS.items()) + ')')
    p.add_argument('--frequency', type=float, default=FREQUENCY,
                   help=f'load test frequency, Hz (default {FREQUENCY:g})')
    p.add_argument('--bone-cv', type=float, default=BONE_CV,
                   help=f'CV of the bone moduli between specimens (default {BONE_CV:g})')
    p.add_argument('--graft-cv', type=float, default=GRAFT_CV,
                   help=f'CV of the graft moduli between specimens (default {GRAFT_CV:g})')
    return p


def _check_args(args, p) -> tuple[list[str], dict[str, float]]:
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.trial import comma_list
    if args.n_intact < 2 or args.n_treated < 2:
        p.error(f'--n-intact and --n-treated must be at least 2 (a group needs a spread), '
                f'got {args.n_intact} and {args.n_treated}')
    if not 0.0 < args.alpha < 0.5:
        p.error(f'--alpha must lie in (0, 0.5), got {args.alpha:g}')
    if not (math.isfinite(args.frequency) and 0.05 <= args.frequency <= 5.0):
        p.error(f'--frequency must lie in [0.05, 5] Hz, got {args.frequency:g}')
    for name in ('bone_cv', 'graft_cv'):
        v = getattr(args, name)
        if not (math.isfinite(v) and 0.0 <= v <= 1.0):
            p.error(f'--{name.replace("_", "-")} must lie in [0, 1], got {v:g}')
    axes = comma_list(args.directions)
    bad = [a for a in axes if a not in DIRECTIONS]
    if bad or not axes or len(set(axes)) != len(axes):
        p.error(f'--directions {args.directions!r}: each of x, y, z, rx, ry, rz at most once')
    try:
        amp = _amplitudes(args.amplitude, axes)
    except ValueError as err:
        p.error(str(err))
    if args.out.exists() and any((args.out / r).exists() for r in RESULTS):
        p.error(f'--out {args.out} holds results already: choose another directory')
    return [a for a in AXES if a in axes], amp


def run_study(base: dict, protocols: dict[str, Any], amp: dict[str, float], args, rig,
              out: Path) -> tuple[dict[str, Any], dict[str, list[str]]]:
    """Every trial on every specimen drawn, then the statistics.

    Each specimen's document goes to OUT/specimens/NAME/specimen.yaml and each trial to
    OUT/specimens/NAME/DIRECTION (run with the adaptive controller, bone_load_params). A
    trial that raises ValueError, RuntimeError or OSError is invalid, not the end of the
    study.

    Parameters
    ----------
    base : dict
        The tibia_construct document with a graft.
    protocols : dict of str to LoadProtocol
        Per direction, in AXES order, its load test (load_protocol).
    amp : dict of str to float
        Per direction, its amplitude, N or N*m.
    args : argparse.Namespace
        The parsed arguments (group sizes, seed, CVs, alpha, frequency, specimen_file).
    rig : hexabio_kinematics.rig.Rig
        The rig.
    out : Path
        The output directory.

    Returns
    -------
    result : dict
        study, thesis, parameters, methods; summary: per direction direction_summary's
        figures (or an error) with label, units, n, load_amplitude, load_units,
        model_ratio (the specimen files' nominal K_ii ratio), rig_stiffness and
        rig_over_intact (the rig's collocated and non-collocated stiffness at home over the
        intact mean); specimens: per specimen its trials (stiffness_from_bag's figures,
        valid, invalid_reasons); valid.
    failures : dict of str to list of str
        Per trial label ('NAME DIRECTION'), its invalid reasons (empty when valid).
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.load_trials import run_load_trial
    from hexabio_sim.specimens import specimen_from_dict

    params = bone_load_params()
    axes = list(protocols)
    drawn = draw_specimens(base, args.n_intact, args.n_treated, args.seed, args.bone_cv,
                           args.graft_cv)
    total, k = len(drawn) * len(axes), 0
    specimens, failures = [], {}
    for group, doc in drawn:
        d = out / 'specimens' / doc['name']
        d.mkdir(parents=True, exist_ok=True)
        (d / 'specimen.yaml').write_text(yaml.safe_dump(doc, sort_keys=False))
        entry = {'name': doc['name'], 'group': group, 'description': doc['description'],
                 'trials': {}}
        for a in axes:
            k += 1
            label = f'{doc["name"]} {a}'
            specimen = specimen_from_dict(rig, doc, str(d / 'specimen.yaml'))
            t_wall = time.monotonic()
            trial: dict[str, Any] = {'label': label, 'units': STIFFNESS_UNITS[AXES.index(a)],
                                     'dir': str((d / a).relative_to(out))}
            try:
                report = run_load_trial(protocols[a], specimen, 'adaptive', d / a, rig=rig,
                                        params=params, metadata={'study': 'bone-graft',
                                                                 'group': group})
                trial.update(valid=report['valid'],
                             invalid_reasons=list(report['invalid_reasons']))
                trial.update(stiffness_from_bag(d / a / 'bag', protocols[a],
                                                specimen.T_base_neutral, rig))
                short = load_shortfall(a, amp[a], trial['load_range'])
                if short:
                    trial.update(valid=False, invalid_reasons=trial['invalid_reasons'] + [short])
            except (ValueError, RuntimeError, OSError) as err:
                trial.update(valid=False, invalid_reasons=[f'{type(err).__name__}: {err}'])
            failures[label] = trial['invalid_reasons']
            entry['trials'][a] = trial
            status = ('valid' if trial['valid'] else
                      'INVALID: ' + '; '.join(trial['invalid_reasons']))
            value = (f'{trial["stiffness"]:.4g} {trial["units"]} (R^2 {trial["r_squared"]:.5f})'
                     if 'stiffness' in trial else 'no stiffness')
            print(f'[{k}/{total}] {label:16s} {DIRECTIONS[a][0]:27s} {value}, {status}, '
                  f'{time.monotonic() - t_wall:.1f} s', flush=True)
        specimens.append(entry)
    return _result(base, axes, amp, args, rig, specimens), failures


def _result(base, axes, amp, args, rig, specimens) -> dict[str, Any]:
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_kinematics.stiffness import system_stiffness
    from hexabio_sim.specimens.tibia import construct_stiffness, intact_dict, TibiaConstructSpec

    K_model = {'treated': np.diag(construct_stiffness(TibiaConstructSpec.model_validate(base))),
               'intact': np.diag(construct_stiffness(TibiaConstructSpec.model_validate(
                   intact_dict(base))))}
    K_rig = {d: np.diag(system_stiffness(rig, rig.T_home, d))
             for d in ('collocated', 'non_collocated')}
    summary = {}
    for a in axes:
        i = AXES.index(a)
        vals = {g: np.array([sp['trials'][a]['stiffness'] for sp in specimens
                             if sp['group'] == g and sp['trials'][a].get('valid')])
                for g in ('intact', 'treated')}
        try:
            s = direction_summary(vals['intact'], vals['treated'], args.alpha)
        except ValueError as err:
            s = {'error': f'no statistics: {err}'}
        s.update(label=DIRECTIONS[a][0], units=STIFFNESS_UNITS[i],
                 n={g: int(len(v)) for g, v in vals.items()},
                 load_amplitude=amp[a], load_units=LOAD_UNITS[i],
                 model_ratio=float(K_model['treated'][i] / K_model['intact'][i]),
                 rig_stiffness={d: float(K[i]) for d, K in K_rig.items()})
        if 'intact_mean' in s:
            s['rig_over_intact'] = {d: float(K[i] / s['intact_mean']) for d, K in K_rig.items()}
        summary[a] = s
    return {
        'study': 'bone-graft', 'thesis': 'Ding 2013, 6.3.1, Fig 6.4',
        'parameters': {'n_intact': args.n_intact, 'n_treated': args.n_treated,
                       'seed': args.seed, 'alpha': args.alpha, 'frequency': args.frequency,
                       'bone_cv': args.bone_cv, 'graft_cv': args.graft_cv,
                       'specimen_file': str(args.specimen_file), 'directions': axes,
                       'amplitude': {a: amp[a] for a in axes}},
        'methods': {
            'stiffness': 'slope of measured load (minus specimen/wrench) on measured '
                         'displacement (specimen/pose + fixture deflection) over the '
                         'analysed cycle; the other five DOFs held',
            'ci_intact': 't-interval of the intact values over their mean',
            'ci_treated': "Fieller's interval of mean(treated) / mean(intact), Welch-"
                          'Satterthwaite df at the estimate (the intact mean\'s uncertainty '
                          'included)',
            'test': "Welch's t-test (scipy.stats.ttest_ind, equal_var=False), two-sided",
            'model_ratio': "the specimen files' own K_ii ratio (nominal, no scatter): a "
                           'reference, not a measurement'},
        'summary': summary, 'specimens': specimens,
        'valid': all(t.get('valid') for sp in specimens for t in sp['trials'].values()),
    }


def main(argv: list[str] | None = None) -> int:
    """``hexabio study bone-graft``: run the study, write and print its results.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``hexabio study bone-graft`` (default: sys.argv[1:]).

    Returns
    -------
    int
        0 when every trial is valid, 1 when one is invalid or could not run (the reasons
        last on stderr), 2 for a bad specimen file or an amplitude beyond the load limits.

    Raises
    ------
    SystemExit
        With 2 from argparse for bad arguments or an --out that holds results.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.report.trial_report import json_ready
    from hexabio_core.schema import read_yaml
    from hexabio_kinematics import default_rig
    from hexabio_sim.specimens.base import SpecimenError, validate_spec
    from hexabio_sim.specimens.tibia import default_tibia_path, TibiaConstructSpec

    p = build_parser()
    args = p.parse_args(argv)
    axes, amp = _check_args(args, p)
    args.specimen_file = args.specimen_file or default_tibia_path()
    prog = 'hexabio study bone-graft'
    try:
        base = read_yaml(args.specimen_file, SpecimenError, 'specimen file')
        if not isinstance(base, dict) or base.get('model') != 'tibia_construct':
            raise SpecimenError(f'invalid specimen file {args.specimen_file}: model: must be '
                                'tibia_construct')
        spec = validate_spec(TibiaConstructSpec, base, str(args.specimen_file))
        if spec.graft is None:
            raise SpecimenError(f'invalid specimen file {args.specimen_file}: graft: the '
                                'base document needs the treatment (a graft)')
        # ProtocolError (a ValueError): an amplitude beyond the controller's load limits
        protocols = {a: load_protocol(a, amp[a], args.frequency) for a in axes}
    except ValueError as err:  # SpecimenError too
        print(f'{prog}: {err}', file=sys.stderr)
        return 2
    rig = default_rig()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    t_wall = time.monotonic()
    result, failures = run_study(base, protocols, amp, args, rig, out)
    result['wall_time'] = time.monotonic() - t_wall
    text = format_table(result)
    (out / 'bone_graft.json').write_text(json.dumps(json_ready(result), indent=2))
    (out / 'bone_graft.txt').write_text(text + '\n')
    plot_fig6_4(result, out / 'fig6_4.png')
    print(text)
    print(f'wrote {out / "bone_graft.json"}, bone_graft.txt, fig6_4.png '
          f'({result["wall_time"]:.0f} s)', flush=True)
    return validity.exit_status(prog, failures)
