"""Random spinal units by class, calibrated to published ranges (issue #19).

``random_spine_dict`` (spine.py) scales the ovine default; the classes here are written from
the literature instead, so a controller is developed against what labs test: human lumbar and
cervical units, degenerated or injured ones, stiff ones and strongly coupled ones. Each draw
is a spine_fsu document (spine.SpineSpecimenSpec) whose rotational axes are calibrated per
direction so the elastic element reaches the drawn range of motion (ROM) at the class's
reference moment, with the drawn neutral zone (NZ); the translational axes scale the ovine
default's (whose calibration is in specimen_ovine_lumbar_fsu.yaml).

Calibration of a rotational direction (ROM theta at moment M, NZ a from neutral, as the
ovine file): the stiffening length is half the elastic-zone width w = theta - a, so
f(theta) = knz theta + 2 kez w = M - slip; the NZ stiffness knz carries a share psi of M at
the ROM (15-35 %, as the ovine file's LB, FE and AR do); the hysteresis slip load is 2.5 %
of M, its stiffness 10x knz; the viscoelastic branch 30 % of kez relaxing in 2 s; damping
1 ms x kez.

Sources of the ranges (the numbers are in CLASSES; "weak" as physical-parameters.md):
- human lumbar: ROM at 10 N*m and NZ of L3-4 to L5-S1 (Yamamoto et al. 1989 Spine
  14:1256): flexion 7.5-10.0 deg, extension 3.7-7.8 deg, lateral bending 5.5-5.7 deg a side
  (widened to 4.7-6.6 deg, project choice: single specimens scatter by ~1-2 deg), axial
  rotation 1.4-2.6 deg a side; NZ (both sides) FE 1.4-3.0, LB 1.4-1.8, AR 0.4-0.7 deg.
  Shear stiffness 53-140 N/mm under large loads (J Biomech 1986;19:79): 0.28-0.74x the ovine
  default's 190 N/mm final tangent; axial 0.5-2x the ovine ~1000 N/mm (human discs
  190-3660 N/mm dynamic, Izambert et al. 2003).
- human cervical (C2-C7): ROM at 1.5 N*m, the moment Panjabi et al. 2001 (Spine 26:2692)
  applied, weak: flexion 3-8 deg, extension 3-7 deg, LB 3.5-5 deg a side (their mean LB over
  all levels 7.9 deg), AR 2.5-5.5 deg a side; NZ 30-50 % of ROM (project choice: the cervical
  NZ is a larger share of ROM than the lumbar 15-30 %). Shear 0.15-0.35x and axial
  0.5-1.3x the ovine default (lower cervical shear ~30-65 N/mm, compression ~500-1300 N/mm:
  Moroney et al. 1988 J Biomech 21:769, weak). Tested at 1.5 N*m (test_moment).
- degenerated / injured lumbar: a human lumbar draw with the NZ 1.5-3x wider and the
  elastic-zone stiffness 0.5-0.8x (the NZ grows more than ROM with injury: Oxland & Panjabi
  1992 J Biomech 25:1165; laxity of grade 3-4 discs: Mimura et al. 1994 Spine 19:1371).
- stiff lumbar: elastic-zone stiffness 2-3.5x, NZ 0.3-0.6x (severe degeneration, osteophytes:
  ROM falls, Kettler et al. 2011 Eur Spine J 20:578, weak; the issue's "about 3x").
- coupled lumbar: lateral bending with axial rotation both ways, +-0.2-0.5 rad/rad each,
  flexion with anterior shear and lateral bending with lateral shear +-5-15 mm/rad, either
  sign (coupled motions of 20-50 % of the main one: Panjabi et al. 1994 JBJS-Am 76:413,
  weak); the coupling matrix's condition number stays below spine.py's limit of 10.
Every class also draws the compression stiffening gain (1.2-2.0; the ovine fit is 1.625,
Gardner-Morse & Stokes 2004) and is tested with follower loads up to 500 N (Patwardhan et
al. 2003 used up to 1200 N; labs use 280-600 N: Rohlmann 2001, Sjovold 2012).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import zlib

import numpy as np

from hexabio_sim.specimens.spine import scale_axis_stiffness, SpineSpecimenSpec

DEG = math.pi / 180.0
ROT = ('rx', 'ry', 'rz')
# per rotational axis, the [negative, positive] directions' ROM keys: rx lateral bending
# (right, left: symmetric), ry extension (-) / flexion (+), rz axial rotation (symmetric)
_ROM_KEYS = {'rx': ('lb', 'lb'), 'ry': ('ext', 'flex'), 'rz': ('ar', 'ar')}
_NZ_KEYS = {'rx': 'lb', 'ry': 'fe', 'rz': 'ar'}


@dataclass(frozen=True)
class SpineClass:
    """Ranges of one specimen class; (lo, hi) are drawn uniformly unless noted.

    Attributes
    ----------
    name, description : str
        The class's name and what it is.
    test_moment : float
        N*m the moment tests apply.
    reference_moment : float
        N*m the ROM ranges are stated at.
    rom : dict of str to (float, float)
        deg a side: flex, ext, lb, ar.
    nz_total : dict of str to (float, float) or None
        deg, both sides: fe, lb, ar.
    nz_fraction : (float, float) or None
        Or: NZ a side as a fraction of ROM.
    shear_factor : (float, float)
        x the ovine default's x, y axes.
    axial_factor : (float, float)
        x the ovine default's z axis.
    nz_scale : (float, float)
        Applied after calibration.
    elastic_scale : (float, float)
        x kez after calibration.
    coupling : dict of (str, str) to (float, float)
        (axis, to): |coefficient| range, random sign; absent pairs keep the ovine
        default's.
    """

    name: str
    description: str
    test_moment: float                       # N*m the moment tests apply
    reference_moment: float                  # N*m the ROM ranges are stated at
    rom: dict[str, tuple[float, float]]      # deg a side: flex, ext, lb, ar
    nz_total: dict[str, tuple[float, float]] | None = None  # deg, both sides: fe, lb, ar
    nz_fraction: tuple[float, float] | None = None  # or: NZ a side as a fraction of ROM
    shear_factor: tuple[float, float] = (0.28, 0.74)   # x the ovine default's x, y axes
    axial_factor: tuple[float, float] = (0.5, 2.0)     # x the ovine default's z axis
    nz_scale: tuple[float, float] = (1.0, 1.0)         # applied after calibration
    elastic_scale: tuple[float, float] = (1.0, 1.0)    # x kez after calibration
    coupling: dict[tuple[str, str], tuple[float, float]] = field(default_factory=dict)
    # (axis, to): |coefficient| range, random sign; absent pairs keep the ovine default's


_LUMBAR = dict(test_moment=7.5, reference_moment=10.0,
               rom={'flex': (7.5, 10.0), 'ext': (3.7, 7.8), 'lb': (4.7, 6.6),
                    'ar': (1.4, 2.6)},
               nz_total={'fe': (1.4, 3.0), 'lb': (1.4, 1.8), 'ar': (0.4, 0.7)})

CLASSES: dict[str, SpineClass] = {c.name: c for c in (
    SpineClass('human_lumbar', 'human lumbar FSU (Yamamoto 1989 L3-S1)', **_LUMBAR),
    SpineClass('human_cervical', 'human lower cervical FSU (Panjabi 2001)',
               test_moment=1.5, reference_moment=1.5,
               rom={'flex': (3.0, 8.0), 'ext': (3.0, 7.0), 'lb': (3.5, 5.0),
                    'ar': (2.5, 5.5)},
               nz_fraction=(0.3, 0.5), shear_factor=(0.15, 0.35), axial_factor=(0.5, 1.3)),
    SpineClass('degenerated', 'degenerated or injured lumbar FSU: lax, wide NZ',
               **_LUMBAR, nz_scale=(1.5, 3.0), elastic_scale=(0.5, 0.8)),
    SpineClass('stiff', 'stiff lumbar FSU: small NZ, 2-3.5x elastic stiffness',
               **_LUMBAR, nz_scale=(0.3, 0.6), elastic_scale=(2.0, 3.5)),
    SpineClass('coupled', 'human lumbar FSU with strong coupling, either sign',
               **_LUMBAR, coupling={('rx', 'rz'): (0.2, 0.5), ('rz', 'rx'): (0.2, 0.5),
                                    ('x', 'ry'): (0.005, 0.015),
                                    ('y', 'rx'): (0.005, 0.015)}),
)}

# the fixed seed set the tests run (class_specimens(base, 1, TEST_SEED): one a class)
TEST_SEED = 0


def _calibrate(ax: dict, rom: tuple[float, float], nz: tuple[float, float], M: float,
               psi: float) -> None:
    """Write one rotational axis's elastic parameters (rad, N*m) (module docstring).

    For ROM (neg, pos) and NZ (neg, pos) a side at moment M.
    """
    slip = 0.025 * M
    nz_mean = 0.5 * (nz[0] + nz[1])
    knz = psi * M / (0.5 * (rom[0] + rom[1]))
    kez, xs = [], []
    for theta, a in zip(rom, nz):
        if theta <= 1.5 * a:
            raise ValueError(f'ROM {theta / DEG:.3g} deg within 1.5x its NZ {a / DEG:.3g}')
        w = theta - a
        k = (M - slip - knz * theta) / (2.0 * w)
        kez.append(k)
        xs.append(0.5 * w)
    k_mean = 0.5 * (kez[0] + kez[1])
    ax.update(neutral_zone=list(nz), neutral_stiffness=knz, elastic_stiffness=kez,
              stiffening=xs, transition=0.25 * nz_mean, damping=1e-3 * k_mean,
              viscoelastic={'stiffness': 0.3 * k_mean, 'time_constant': 2.0},
              hysteresis={'stiffness': 10.0 * knz, 'slip_load': slip})


def spine_class(cls: str | SpineClass) -> SpineClass:
    """The class named cls (ValueError naming it and the known ones if unknown).

    Parameters
    ----------
    cls : str or SpineClass
        A name in CLASSES, or a class (returned as it is).

    Returns
    -------
    SpineClass
        The class.

    Raises
    ------
    ValueError
        Naming cls and the known classes, when it is unknown.
    """
    if isinstance(cls, SpineClass):
        return cls
    if cls not in CLASSES:
        raise ValueError(f'unknown specimen class {cls!r}; known: {", ".join(CLASSES)}')
    return CLASSES[cls]


def random_class_spine(base: dict, cls: str | SpineClass, rng: np.random.Generator,
                       name: str | None = None) -> dict:
    """A spine_fsu document of class cls drawn with rng.

    The document's ``description`` names the class and every drawn value; failure loads
    are dropped.

    Parameters
    ----------
    base : dict
        The ovine default document (its translational axes and coupling are the template).
    cls : str or SpineClass
        The class.
    rng : numpy.random.Generator
        The draws' generator.
    name : str or None, optional
        The document's name (default: the class's name + '-random').

    Returns
    -------
    dict
        The document, validated (the coupling's condition number included).

    Raises
    ------
    ValueError
        When cls is unknown or a drawn ROM is within 1.5x its NZ.
    pydantic.ValidationError
        When base or the drawn document is not a valid spine_fsu document.
    """
    c = spine_class(cls)
    doc = SpineSpecimenSpec.model_validate(base).model_dump(mode='json')
    doc.pop('poroelastic', None)

    def u(r):
        return float(rng.uniform(*r))
    drawn: dict[str, float] = {}
    rom = {k: u(r) * DEG for k, r in c.rom.items()}
    drawn.update({f'rom_{k}_deg': v / DEG for k, v in rom.items()})
    M = c.reference_moment
    psi = u((0.15, 0.35))
    drawn['nz_stiffness_share'] = psi
    nz_scale, el_scale = u(c.nz_scale), u(c.elastic_scale)
    drawn.update(nz_scale=nz_scale, elastic_scale=el_scale)
    for a in ROT:
        kn, kp = _ROM_KEYS[a]
        r = (rom[kn], rom[kp])
        if c.nz_total is not None:
            half = 0.5 * u(c.nz_total[_NZ_KEYS[a]]) * DEG
            nz = (half, half)
        else:
            f = u(c.nz_fraction)
            nz = (f * r[0], f * r[1])
        drawn[f'nz_{a}_deg'] = (nz[0] + nz[1]) / DEG
        ax = doc['axes'][a]
        _calibrate(ax, r, nz, M, psi)
        ax.pop('failure_load', None)
        if nz_scale != 1.0:  # a lax or a tight NZ, the ROM follows
            ax['neutral_zone'] = [v * nz_scale for v in ax['neutral_zone']]
            ax['transition'] *= nz_scale
            ax['neutral_stiffness'] /= nz_scale  # the NZ boundary's load is kept
            ax['hysteresis'] = dict(ax['hysteresis'],
                                    stiffness=ax['hysteresis']['stiffness'] / nz_scale)
        if el_scale != 1.0:
            ax['elastic_stiffness'] = [v * el_scale for v in ax['elastic_stiffness']]
            ax['damping'] *= el_scale
            ax['viscoelastic'] = dict(ax['viscoelastic'],
                                      stiffness=ax['viscoelastic']['stiffness'] * el_scale)
    for a, r in (('x', c.shear_factor), ('y', c.shear_factor), ('z', c.axial_factor)):
        k = u(r)
        drawn[f'{a}_factor'] = k
        scale_axis_stiffness(doc['axes'][a], k)
        doc['axes'][a].pop('failure_load', None)
    coupling = {(e['axis'], e['to']): e['coefficient'] for e in doc['coupling']}
    for pair, r in c.coupling.items():
        coupling[pair] = float(rng.choice((-1.0, 1.0))) * u(r)
        drawn[f'coupling_{pair[0]}_{pair[1]}'] = coupling[pair]
    doc['coupling'] = [{'axis': a, 'to': b, 'coefficient': v} for (a, b), v in coupling.items()]
    gain = u((1.2, 2.0))
    drawn['compression_stiffening_gain'] = gain
    doc['compression_stiffening'] = dict(doc['compression_stiffening'], gain=gain)
    doc['name'] = name or f'{c.name}-random'
    doc['description'] = (f'class {c.name} ({c.description}), test moment '
                          f'{c.test_moment:g} N*m; drawn: '
                          + ', '.join(f'{k} {v:.4g}' for k, v in drawn.items()))
    SpineSpecimenSpec.model_validate(doc)  # the coupling's condition number included
    return doc


def class_specimens(base: dict, n_per_class: int, seed: int,
                    classes: list[str] | None = None) -> list[tuple[str, dict]]:
    """Draw n_per_class documents of each class, reproducibly from seed.

    Each class its own stream, keyed by its name: adding a class leaves the others' draws.

    Parameters
    ----------
    base : dict
        The ovine default document.
    n_per_class : int
        Draws per class.
    seed : int
        The seed.
    classes : list of str or None, optional
        The classes' names (default: every one in CLASSES), each checked before anything
        is drawn.

    Returns
    -------
    list of (str, dict)
        [(class, document)], named '<class>-<seed>-<n>'.

    Raises
    ------
    ValueError
        When a class is unknown.
    """
    out = []
    names = classes or list(CLASSES)
    for cname in names:  # every name checked before anything is drawn
        spine_class(cname)
    for cname in names:
        rng = np.random.default_rng([seed, zlib.crc32(cname.encode())])
        for n in range(n_per_class):
            out.append((cname, random_class_spine(base, cname, rng,
                                                  name=f'{cname}-{seed}-{n}')))
    return out
