"""Random spinal units by class (hexabio_sim.specimens.spine_family, issue #19): each class's draws
against the ranges its docstring states (ROM of the elastic element at the reference moment,
neutral zones, the degenerated and stiff scalings, coupling, stiffening gain), reproducible
per seed and per class, unknown classes refused, and a draw of each class under ideal load
control in the simulator."""
import copy
import math

import numpy as np
import pytest
import yaml

import hexabio_kinematics as hk
from hexabio_sim.specimens import specimen_from_dict
from hexabio_sim.specimens.spine import AXES, default_spine_path, SpineSpecimen, SpineSpecimenSpec
from hexabio_sim.specimens.spine_family import (
    class_specimens,
    CLASSES,
    random_class_spine,
    TEST_SEED,
)

DEG = math.pi / 180
RX, RY, RZ = 3, 4, 5
N_DRAWS = 20
# per rotational axis: (index, [negative, positive] ROM keys, NZ key), as the module's
# docstring: rx lateral bending (symmetric), ry extension (-) / flexion (+), rz axial rotation
DIRECTIONS = {'rx': (RX, ('lb', 'lb'), 'lb'), 'ry': (RY, ('ext', 'flex'), 'fe'),
              'rz': (RZ, ('ar', 'ar'), 'ar')}
HEALTHY = ('human_lumbar', 'human_cervical', 'coupled')  # ROM calibrated to the drawn one
SCALED = {'degenerated': 1, 'stiff': -1}  # ROM beyond (+1) / below (-1) the drawn healthy one


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


@pytest.fixture(scope='module')
def base():
    """The shipped ovine file as parsed YAML (the family's template)."""
    return yaml.safe_load(default_spine_path().read_text())


@pytest.fixture(scope='module')
def draws(base):
    """{class: [document]}: N_DRAWS of each class from TEST_SEED."""
    out = {c: [] for c in CLASSES}
    for cname, doc in class_specimens(base, N_DRAWS, TEST_SEED):
        out[cname].append(doc)
    return out


def drawn_values(doc):
    """The drawn values the description lists (4 significant digits)."""
    text = doc['description'].split('; drawn: ', 1)[1]
    return {k: float(v) for k, v in (item.rsplit(' ', 1) for item in text.split(', '))}


def elastic_rom(spec, axis, load, sign):
    """|y| at which the (uncoupled, unstiffened) elastic element of axis carries load in the
    direction sign (bisection on SpineSpecimen.elastic_curve), rad."""
    lo, hi = 0.0, 60 * DEG
    assert abs(spec.elastic_curve(axis, sign * hi)[0]) > load
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if abs(spec.elastic_curve(axis, sign * mid)[0]) < load else (lo, mid)
    return 0.5 * (lo + hi)


# --- each class against its stated ranges ------------------------------------------------

def test_every_class_draws_validated_documents_without_failure_loads(rig, base, draws):
    before = copy.deepcopy(base)
    for cname, docs in draws.items():
        assert len(docs) == N_DRAWS
        for n, doc in enumerate(docs):
            SpineSpecimenSpec.model_validate(doc)
            assert isinstance(specimen_from_dict(rig, doc, doc['name']), SpineSpecimen)
            assert doc['name'] == f'{cname}-{TEST_SEED}-{n}'
            assert doc['description'].startswith(f'class {cname} (')
            for a in AXES:
                assert 'failure_load' not in doc['axes'][a]  # robustness runs must not break
            assert 'poroelastic' not in doc
            gain = doc['compression_stiffening']['gain']
            assert 1.2 <= gain <= 2.0
            assert drawn_values(doc)['compression_stiffening_gain'] == pytest.approx(gain,
                                                                                     rel=5e-4)
    assert base == before  # the template is not modified


@pytest.mark.parametrize('cname', sorted(CLASSES))
def test_rotational_axes_follow_the_documented_calibration(draws, cname):
    """Per direction, from the description's drawn ROM theta, NZ a and share psi (module
    docstring): knz = psi M / mean(theta), kez = (M - slip - knz theta) / (2 (theta - a)),
    xs = (theta - a) / 2, slip 2.5 % of M; then NZ x nz_scale with the NZ boundary's load
    kept (knz / nz_scale) and kez x elastic_scale."""
    c = CLASSES[cname]
    M = c.reference_moment
    for doc in draws[cname]:
        v = drawn_values(doc)
        assert c.nz_scale[0] <= v['nz_scale'] <= c.nz_scale[1]
        assert c.elastic_scale[0] <= v['elastic_scale'] <= c.elastic_scale[1]
        assert 0.15 <= v['nz_stiffness_share'] <= 0.35
        for a, (_, keys, _) in DIRECTIONS.items():
            ax = doc['axes'][a]
            theta = [v[f'rom_{k}_deg'] * DEG for k in keys]
            half = [0.5 * v[f'nz_{a}_deg'] * DEG] * 2 if c.nz_total is not None else None
            if half is None:  # cervical: the NZ a side is a fraction of that side's ROM
                frac = [nz / (v['nz_scale'] * t) for nz, t in zip(ax['neutral_zone'], theta)]
                assert frac[0] == pytest.approx(frac[1], rel=1e-3)
                half = [f * t for f, t in zip(frac, theta)]
            knz = v['nz_stiffness_share'] * M / (0.5 * (theta[0] + theta[1]))
            kez = [(M - 0.025 * M - knz * t) / (2 * (t - h)) for t, h in zip(theta, half)]
            assert ax['neutral_zone'] == pytest.approx([v['nz_scale'] * h for h in half],
                                                       rel=2e-3)
            assert ax['neutral_stiffness'] == pytest.approx(knz / v['nz_scale'], rel=2e-3)
            assert ax['elastic_stiffness'] == pytest.approx(
                [v['elastic_scale'] * k for k in kez], rel=5e-3)
            assert ax['stiffening'] == pytest.approx([0.5 * (t - h)
                                                      for t, h in zip(theta, half)], rel=2e-3)
            assert ax['hysteresis']['slip_load'] == pytest.approx(0.025 * M, rel=1e-12)


@pytest.mark.parametrize('cname', sorted(CLASSES))
def test_elastic_range_of_motion_per_direction(rig, draws, cname):
    """The elastic element's ROM at the reference moment minus the hysteresis slip: the drawn
    ROM (in the class's range) for the healthy classes; beyond the drawn healthy ROM it was
    scaled from for degenerated, below it for stiff."""
    c = CLASSES[cname]
    load = c.reference_moment - 0.025 * c.reference_moment
    ratios = []
    for doc in draws[cname]:
        s = specimen_from_dict(rig, doc, doc['name'])
        v = drawn_values(doc)
        for a, (i, keys, _) in DIRECTIONS.items():
            for sign, k in zip((-1, 1), keys):
                theta = elastic_rom(s, i, load, sign) / DEG
                drawn = v[f'rom_{k}_deg']
                lo, hi = c.rom[k]
                assert lo <= drawn <= hi
                if cname in HEALTHY:
                    # the calibration neglects the NZ/EZ transition's smoothing: <= 1 %
                    assert theta == pytest.approx(drawn, rel=0.01), (doc['name'], a, sign)
                    assert lo <= theta <= hi, (doc['name'], a, sign, theta)
                else:
                    ratios.append(theta / drawn)
                    assert SCALED[cname] * (theta - drawn) > 0, (doc['name'], a, sign)
    if cname == 'degenerated':  # NZ 1.5-3x, kez 0.5-0.8x: a clearly larger ROM
        assert min(ratios) > 1.1
    elif cname == 'stiff':      # NZ 0.3-0.6x, kez 2-3.5x: a clearly smaller one
        assert max(ratios) < 0.9


@pytest.mark.parametrize('cname', sorted(CLASSES))
def test_neutral_zones_lie_in_the_stated_ranges(draws, cname):
    c = CLASSES[cname]
    for doc in draws[cname]:
        v = drawn_values(doc)
        for a, (_, keys, nz_key) in DIRECTIONS.items():
            nz = np.array(doc['axes'][a]['neutral_zone']) / DEG
            if c.nz_total is not None:  # both sides, scaled by the class's nz_scale
                lo, hi = c.nz_total[nz_key]
                assert nz[0] == pytest.approx(nz[1], rel=1e-12)
                total = nz.sum() / v['nz_scale']
                assert lo * (1 - 5e-4) <= total <= hi * (1 + 5e-4), (doc['name'], a, total)
                assert (c.nz_scale[0] * lo * (1 - 1e-3) <= nz.sum()
                        <= c.nz_scale[1] * hi * (1 + 1e-3))
            else:  # a fraction of each side's ROM
                rom = np.array([v[f'rom_{k}_deg'] for k in keys])
                f = nz / rom
                assert np.all((c.nz_fraction[0] * (1 - 1e-3) <= f)
                              & (f <= c.nz_fraction[1] * (1 + 1e-3))), (doc['name'], a, f)
    if cname == 'degenerated':  # wider than any healthy lumbar NZ can be: up to 3x
        widest = max(sum(d['axes']['ry']['neutral_zone']) / DEG for d in draws[cname])
        assert widest > CLASSES['human_lumbar'].nz_total['fe'][1]
    if cname == 'stiff':
        narrowest = min(sum(d['axes']['ry']['neutral_zone']) / DEG for d in draws[cname])
        assert narrowest < CLASSES['human_lumbar'].nz_total['fe'][0]


@pytest.mark.parametrize('cname', sorted(CLASSES))
def test_translational_axes_scale_the_ovine_default(base, draws, cname):
    c = CLASSES[cname]
    ovine = SpineSpecimenSpec.model_validate(base).model_dump(mode='json')['axes']
    for doc in draws[cname]:
        v = drawn_values(doc)
        for a, r in (('x', c.shear_factor), ('y', c.shear_factor), ('z', c.axial_factor)):
            k = doc['axes'][a]['neutral_stiffness'] / ovine[a]['neutral_stiffness']
            assert r[0] <= k <= r[1]
            assert k == pytest.approx(v[f'{a}_factor'], rel=5e-4)
            assert doc['axes'][a]['elastic_stiffness'] == pytest.approx(
                [k * e for e in ovine[a]['elastic_stiffness']], rel=1e-12)
            assert doc['axes'][a]['neutral_zone'] == ovine[a]['neutral_zone']


def test_coupled_class_has_strong_coupling_of_either_sign(base, draws):
    c = CLASSES['coupled']
    ovine = {(e['axis'], e['to']): e['coefficient'] for e in base['coupling']}
    signs = {pair: set() for pair in c.coupling}
    for doc in draws['coupled']:
        coupling = {(e['axis'], e['to']): e['coefficient'] for e in doc['coupling']}
        v = drawn_values(doc)
        for pair, (lo, hi) in c.coupling.items():
            assert lo <= abs(coupling[pair]) <= hi, (doc['name'], pair, coupling[pair])
            assert coupling[pair] == pytest.approx(v[f'coupling_{pair[0]}_{pair[1]}'],
                                                   rel=5e-4)
            signs[pair].add(np.sign(coupling[pair]))
        for pair, value in ovine.items():  # pairs the class does not draw keep the default
            if pair not in c.coupling:
                assert coupling[pair] == value
    assert all(s == {-1.0, 1.0} for s in signs.values()), signs
    # the other classes keep the ovine default's coupling
    for cname in set(CLASSES) - {'coupled'}:
        for doc in draws[cname]:
            assert {(e['axis'], e['to']): e['coefficient'] for e in doc['coupling']} == ovine


def test_coupling_matrices_are_well_conditioned(rig, draws):
    worst = 0.0
    for docs in draws.values():
        for doc in docs:
            cond = np.linalg.cond(specimen_from_dict(rig, doc, doc['name']).C)
            assert cond < 10.0
            worst = max(worst, cond)
    assert worst > 1.5  # the coupled class does couple strongly


# --- reproducibility and errors ----------------------------------------------------------

def test_draws_are_reproducible_per_seed_and_per_class(base):
    first = class_specimens(base, 2, 5)
    assert [c for c, _ in first] == [c for c in CLASSES for _ in range(2)]
    assert class_specimens(base, 2, 5) == first
    other = class_specimens(base, 2, 6)
    assert [c for c, _ in other] == [c for c, _ in first]
    for (_, a), (_, b) in zip(first, other):
        assert a['axes'] != b['axes']
    # each class has its own stream: one class alone draws what it draws in the full call
    for cname in CLASSES:
        alone = class_specimens(base, 2, 5, classes=[cname])
        assert alone == [(c, d) for c, d in first if c == cname]
    # ... a stream of its own, not a copy of another's: the classes drawn from the same
    # lumbar ranges draw other ROMs
    lumbar = [drawn_values(d) for c, d in first if c in ('human_lumbar', 'degenerated',
                                                            'stiff', 'coupled')]
    assert len({v['rom_flex_deg'] for v in lumbar}) == len(lumbar)
    # and more draws of a class extend its sequence
    assert class_specimens(base, 3, 5, classes=['stiff'])[:2] == \
        [(c, d) for c, d in first if c == 'stiff']


def test_an_unknown_class_is_refused_naming_it(base):
    with pytest.raises(ValueError, match="'human_thoracic'.*human_lumbar"):
        class_specimens(base, 1, 0, classes=['human_lumbar', 'human_thoracic'])
    with pytest.raises(ValueError, match="'human_thoracic'"):
        random_class_spine(base, 'human_thoracic', np.random.default_rng(0))


# --- in the simulator --------------------------------------------------------------------

@pytest.mark.parametrize('cname', sorted(CLASSES))
def test_a_class_specimen_flexes_to_its_range_under_ideal_load_control(rig, base, cname):
    """A flexion ramp to the class's test moment (7.5 N*m lumbar, 1.5 N*m cervical) over 5 s,
    held 10 s (5 relaxation times of the viscoelastic branch): the flexion grows
    monotonically to the elastic element's deformation at the test moment less the slip, and
    stays within the ROM at the reference moment."""
    c = CLASSES[cname]
    (_, doc), = class_specimens(base, 1, TEST_SEED, classes=[cname])
    s = specimen_from_dict(rig, doc, doc['name'])
    dt = 2e-3
    t = np.arange(0.0, 15.0, dt)
    load = np.zeros((t.size, 6))
    load[:, RY] = c.test_moment * np.minimum(t / 5.0, 1.0)
    d = s.ideal_response(load, dt)
    assert np.isfinite(d).all()
    assert np.all(np.diff(d[:, RY]) >= -1e-12)  # monotone: ramp, then creep under the hold
    expected = elastic_rom(s, RY, c.test_moment - 0.025 * c.reference_moment, 1)
    at_reference = elastic_rom(s, RY, 0.975 * c.reference_moment, 1)
    assert d[-1, RY] == pytest.approx(expected, rel=0.005)  # measured 0.07 % below
    assert d[-1, RY] <= at_reference * 1.001
    if c.test_moment < c.reference_moment:
        assert d[-1, RY] < 0.95 * at_reference
    if cname in HEALTHY:  # and that is the drawn flexion ROM at the reference moment
        assert at_reference / DEG == pytest.approx(drawn_values(doc)['rom_flex_deg'],
                                                   rel=0.01)
