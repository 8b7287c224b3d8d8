"""Impaction bone grafting (thesis 6.3.1, Fig 6.4): the tibia construct's stiffness from
beam theory against closed forms and brute-force integrals, its file validation, the
study's statistics, and ``hexabio study bone-graft`` end to end in its own process."""
import copy
import json
import math

import numpy as np
import pytest
from scipy import stats
import yaml

from hexabio_kinematics import default_rig
from hexabio_sim.specimens import specimen_from_dict, tibia
from hexabio_sim.specimens.base import SpecimenError
from hexabio_studies import bone_graft as bg

from helpers.processes import run


@pytest.fixture(scope='module')
def base():
    """The shipped document, validated (YAML 1.1 reads 17.0e9 as a string: pydantic converts)."""
    doc = yaml.safe_load(tibia.default_tibia_path().read_text())
    return tibia.TibiaConstructSpec.model_validate(doc).model_dump(mode='json')


def _tube(length=0.1, d=0.03, t=0.004, E=17e9, G=3.3e9):
    return {'schema_version': 1, 'name': 'tube', 'model': 'tibia_construct',
            'materials': {'cortical': {'modulus': E, 'shear_modulus': G},
                          'cancellous': {'modulus': 0.5e9, 'shear_modulus': 0.2e9}},
            'segments': [{'name': 'shaft', 'length': length, 'outer_diameter': d,
                          'cortical_thickness': t, 'core': 'hollow'}],
            'damping_time': 0.0, 'preload_wrench': [0.0] * 6}


def test_uniform_tube_is_a_timoshenko_cantilever_at_its_tip():
    L, d, t, E, G = 0.12, 0.028, 0.005, 17e9, 3.3e9
    C = tibia.construct_compliance(tibia.TibiaConstructSpec.model_validate(
        _tube(L, d, t, E, G)))
    ro, ri = d / 2, d / 2 - t
    A, I, J = math.pi * (ro ** 2 - ri ** 2), math.pi / 4 * (ro ** 4 - ri ** 4), \
        math.pi / 2 * (ro ** 4 - ri ** 4)
    m = ri / ro  # Cowper 1966, hollow circle, nu 0.3
    k = 6 * 1.3 * (1 + m * m) ** 2 / (8.8 * (1 + m * m) ** 2 + 23.6 * m * m)
    expected = np.zeros((6, 6))
    expected[0, 0] = expected[1, 1] = L ** 3 / (3 * E * I) + L / (k * G * A)
    expected[2, 2] = L / (E * A)
    expected[3, 3] = expected[4, 4] = L / (E * I)
    expected[5, 5] = L / (G * J)
    # the fixed end lies along -z: a force +x at the tip turns it about +y
    expected[0, 4] = expected[4, 0] = L ** 2 / (2 * E * I)
    expected[1, 3] = expected[3, 1] = -L ** 2 / (2 * E * I)
    np.testing.assert_allclose(C, expected, rtol=1e-12, atol=1e-14 * np.abs(expected).max())


def test_grafted_section_integrals_match_a_fine_grid(base):
    spec = tibia.TibiaConstructSpec.model_validate(base)
    seg, g = spec.segments[0], spec.graft
    sec = tibia.section_stiffness(seg, spec.materials, g)
    # brute force: the modulus on a fine polar grid (midpoint rule), the same g g^T
    R, r_core = seg.outer_diameter / 2, seg.outer_diameter / 2 - seg.cortical_thickness
    r_edges = np.concatenate([np.linspace(0, r_core, 400), np.linspace(r_core, R, 60)[1:]])
    r = 0.5 * (r_edges[1:] + r_edges[:-1])
    dr = np.diff(r_edges)
    th = (np.arange(1440) + 0.5) * 2 * np.pi / 1440
    rr, tt = np.meshgrid(r, th, indexing='ij')
    dA = np.outer(dr * r, np.full(th.size, 2 * np.pi / th.size))
    deg = np.degrees(tt)
    in_sector = (deg >= g.sector_deg[0]) & (deg < g.sector_deg[1])
    E = np.where(rr > r_core, spec.materials.cortical.modulus, spec.materials.cancellous.modulus)
    E = np.where(in_sector & (rr > g.inner_radius_fraction * r_core), g.modulus, E)
    x, y = rr * np.cos(tt), rr * np.sin(tt)
    gv = np.stack([np.ones_like(x), y, -x])
    A3 = np.einsum('iab,jab,ab->ij', gv, gv, E * dA)
    np.testing.assert_allclose(sec['A3'], A3, rtol=2e-3, atol=2e-3 * np.abs(A3).max())
    # the medial (+y) graft moves the neutral axis laterally: axial load couples with rx
    assert sec['A3'][0, 1] < 0 and abs(sec['A3'][0, 2]) < 1e-9 * abs(sec['A3'][0, 1])


def test_torsion_of_a_ring_with_a_soft_arc_is_bredt_batho():
    # a thin cortical ring whose arc of 120 deg is graft: 4 A^2 / (sum of arc / (G t))
    doc = _tube(d=0.056, t=0.0005)
    doc['segments'][0]['core'] = 'cancellous'
    doc['materials']['cancellous'] = {'modulus': 1.0, 'shear_modulus': 1e-9}  # ~nothing
    graft = {'modulus': 40e6, 'shear_modulus': 15e6, 'depth': 0.1, 'sector_deg': [30, 150],
             'inner_radius_fraction': 0.999999, 'uncontained': True}
    spec = tibia.TibiaConstructSpec.model_validate(dict(doc, graft=graft))
    sec = tibia.section_stiffness(spec.segments[0], spec.materials, spec.graft)
    rm, t = 0.028 - 0.00025, 0.0005
    arcs = 2 * np.pi * rm * np.array([2 / 3, 1 / 3])
    bredt = 4 * (np.pi * rm ** 2) ** 2 / (arcs[0] / (3.3e9 * t) + arcs[1] / (15e6 * t))
    assert sec['GJ'] == pytest.approx(bredt, rel=1e-3)


def test_shipped_construct_is_softer_than_intact_in_every_direction(base):
    K_t = tibia.construct_stiffness(tibia.TibiaConstructSpec.model_validate(base))
    K_i = tibia.construct_stiffness(tibia.TibiaConstructSpec.model_validate(
        tibia.intact_dict(base)))
    for K in (K_t, K_i):
        np.testing.assert_allclose(K, K.T, rtol=1e-12, atol=1e-9 * np.abs(K).max())
        assert np.linalg.eigvalsh(K).min() > 0
    # a softer part in series: K_i - K_t is positive semi-definite (energy argument)
    assert np.linalg.eigvalsh(K_i - K_t).min() > -1e-9 * np.abs(K_i).max()
    ratio = np.diag(K_t) / np.diag(K_i)
    assert (ratio < 1).all() and ratio.min() == ratio[5]  # torsion opens the shell most
    # the bending about the AP axis (rx) suffers more than about the ML axis (ry): the
    # defect is medial
    assert ratio[3] < ratio[4]
    specimen = specimen_from_dict(default_rig(), base, 'shipped')
    np.testing.assert_allclose(specimen.stiffness, K_t)
    np.testing.assert_allclose(specimen.damping, base['damping_time'] * K_t)


@pytest.mark.parametrize('edit, field', [
    (lambda d: d['segments'][0].update(cortical_thickness=0.03), 'segments.0'),
    (lambda d: d['materials']['cortical'].update(modulus=-1.0), 'materials.cortical.modulus'),
    (lambda d: d['graft'].update(depth=0.5), 'graft.depth'),
    (lambda d: d['graft'].update(depth=0.1), 'reaches the hollow segment'),
    (lambda d: d['graft'].update(sector_deg=[150.0, 30.0]), 'sector_deg'),
    (lambda d: d['graft'].update(inner_radius_fraction=1.0), 'graft.inner_radius_fraction'),
    (lambda d: d.update(segments=[]), 'segments'),
    (lambda d: d.update(stiffness=1.0), 'stiffness'),
    (lambda d: d.pop('damping_time'), 'damping_time'),
])
def test_bad_specimen_file_fields_are_named(base, edit, field):
    doc = copy.deepcopy(base)
    edit(doc)
    with pytest.raises(SpecimenError) as err:
        specimen_from_dict(default_rig(), doc, 'bad.yaml')
    assert 'bad.yaml' in str(err.value) and field in str(err.value), str(err.value)


def test_random_groups_have_the_asked_scatter(base):
    rng = np.random.default_rng(3)
    f = np.array([tibia.lognormal_factor(rng, 0.2) for _ in range(20000)])
    assert f.mean() == pytest.approx(1.0, abs=0.01)
    assert f.std() / f.mean() == pytest.approx(0.2, abs=0.01)
    a = bg.draw_specimens(base, 2, 3, seed=5, bone_cv=0.2, graft_cv=0.3)
    b = bg.draw_specimens(base, 2, 3, seed=5, bone_cv=0.2, graft_cv=0.3)
    assert a == b and [g for g, _ in a] == ['intact'] * 2 + ['treated'] * 3
    assert all((d['graft'] is None) == (g == 'intact') for g, d in a)
    assert len({d['materials']['cortical']['modulus'] for _, d in a}) == 5
    with pytest.raises(ValueError, match='needs a graft'):
        tibia.random_tibia_dict(tibia.intact_dict(base), rng, True, 0.2, 0.3, 'x')


def test_fieller_interval_covers_the_true_ratio_at_its_level():
    rng = np.random.default_rng(11)
    hits, n = 0, 2000
    for _ in range(n):
        intact = rng.normal(100.0, 20.0, 4)
        treated = rng.normal(60.0, 25.0, 5)  # unequal variances: Welch's df
        lo, hi = bg.fieller_ratio_ci(treated, intact, 0.05)
        hits += lo <= 0.6 <= hi
    assert 0.93 <= hits / n <= 0.97
    # unbounded when the intact mean is not clear of zero
    assert bg.fieller_ratio_ci(np.array([1.0, 1.1, 0.9]), np.array([0.1, -0.1, 0.2]),
                               0.05) is None


def test_direction_summary_flags_a_difference_welch_finds():
    intact = np.array([10.0, 11.0, 9.0, 10.5])
    treated = np.array([6.0, 7.5, 6.5])
    s = bg.direction_summary(intact, treated, 0.05)
    assert s['normalised_mean']['treated'] == pytest.approx(treated.mean() / intact.mean())
    assert s['p_value'] == pytest.approx(stats.ttest_ind(treated, intact,
                                                         equal_var=False).pvalue)
    assert s['significant'] is True
    assert s['ci']['treated'][1] < 1.0 < s['ci']['intact'][1]
    same = bg.direction_summary(intact, intact[:3] * 1.01, 0.05)
    assert same['significant'] is False and same['ci']['treated'][0] < 1.0


@pytest.fixture(scope='module')
def study(tmp_path_factory, base):
    """The study on 3 + 3 specimens with a small bone scatter and none in the graft: the
    true ratio of the group means is the model's (stiffness ~ the bone factor)."""
    out = tmp_path_factory.mktemp('bone_graft') / 'study'
    r = run('hexabio', 'study', 'bone-graft', '--n-intact', '3', '--n-treated', '3',
            '--bone-cv', '0.02', '--graft-cv', '0', '--seed', '2', '--out', out, timeout=900)
    return out, r


def test_study_recovers_the_true_stiffness_ratio_within_its_ci(study, base):
    out, r = study
    assert r.returncode == 0, r.stderr[-3000:]
    result = json.loads((out / 'bone_graft.json').read_text())
    K_t = np.diag(tibia.construct_stiffness(tibia.TibiaConstructSpec.model_validate(base)))
    K_i = np.diag(tibia.construct_stiffness(tibia.TibiaConstructSpec.model_validate(
        tibia.intact_dict(base))))
    assert list(result['summary']) == list(bg.AXES)
    for i, a in enumerate(bg.AXES):
        s = result['summary'][a]
        true = K_t[i] / K_i[i]
        lo, hi = s['ci']['treated']
        assert lo <= true <= hi, (a, true, s['ci'])
        assert hi - lo < 0.3, (a, s['ci'])  # narrow enough to mean something
        assert s['normalised_mean']['treated'] == pytest.approx(true, rel=0.05)
        assert isinstance(s['significant'], bool)
    # torsion loses most of its stiffness: significant at 3 + 3
    assert result['summary']['rz']['significant'] is True
    # every specimen's measured stiffness against its own model (not used by the study)
    for sp in result['specimens']:
        doc = yaml.safe_load((out / 'specimens' / sp['name'] / 'specimen.yaml').read_text())
        K = np.diag(tibia.construct_stiffness(tibia.TibiaConstructSpec.model_validate(doc)))
        for i, a in enumerate(bg.AXES):
            t = sp['trials'][a]
            assert t['valid'] is True and t['units'] == bg.STIFFNESS_UNITS[i]
            assert t['stiffness'] == pytest.approx(K[i], rel=0.02), (sp['name'], a)


def test_study_writes_its_table_and_figure(study):
    out, r = study
    assert r.returncode == 0, r.stderr[-3000:]
    text = (out / 'bone_graft.txt').read_text()
    assert text.strip() in r.stdout and 'Fig 6.4' in text
    assert sum(line.startswith(a + ' ') for line in text.splitlines() for a in bg.AXES) == 6
    assert (out / 'fig6_4.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert r.stdout.count('[') >= 36 and '[36/36]' in r.stdout  # a line per trial
    for name in ('intact-01', 'treated-03'):
        assert (out / 'specimens' / name / 'rz' / 'report.json').is_file()
    # the same --out again: refused, nothing overwritten
    again = run('hexabio', 'study', 'bone-graft', '--out', out, timeout=60)
    assert again.returncode == 2 and 'holds results' in again.stderr


def _main_status(argv) -> int:
    """bone_graft.main's exit status, argparse's SystemExit included."""
    try:
        return bg.main([str(a) for a in argv])
    except SystemExit as stop:
        return stop.code


@pytest.mark.parametrize('args, message', [
    (['--n-intact', '1'], '--n-intact'),
    (['--directions', 'x,q'], '--directions'),
    (['--amplitude', 'rz=abc'], 'not a number'),
    (['--amplitude', 'z=500'], 'negative z load'),
    (['--amplitude', 'x=5000'], 'beyond the limit'),
    (['--amplitude', 'rz=3', '--directions', 'x'], 'not among --directions'),
    (['--alpha', '0.7'], '--alpha'),
    (['--frequency', '0'], '--frequency'),
])
def test_bad_arguments_exit_2_with_a_reason(tmp_path, capsys, args, message):
    assert _main_status(['--out', tmp_path / 'o', *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / 'o' / 'bone_graft.json').exists()


def test_bad_specimen_file_exits_2_naming_the_field(tmp_path, capsys, base):
    doc = copy.deepcopy(base)
    doc['graft']['sector_deg'] = [10.0]
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(doc))
    assert _main_status(['--out', tmp_path / 'o', '--specimen-file', path]) == 2
    err = capsys.readouterr().err
    assert 'graft.sector_deg' in err and 'bad.yaml' in err
    path.write_text(yaml.safe_dump(tibia.intact_dict(base)))
    assert _main_status(['--out', tmp_path / 'o', '--specimen-file', path]) == 2
    assert 'needs the treatment' in capsys.readouterr().err


def test_the_hexabio_command_refuses_a_bad_argument(tmp_path):
    r = run('hexabio', 'study', 'bone-graft', '--out', tmp_path / 'o', '--n-treated', '1',
            timeout=120)
    assert r.returncode == 2 and '--n-intact and --n-treated must be at least 2' in r.stderr


def test_an_invalid_trial_fails_the_study(tmp_path, base):
    # a construct 1000x softer than bone: beyond the controller's bone compliance bounds,
    # it follows too slowly and the shear test never reaches its load
    doc = copy.deepcopy(base)
    for m in ('cortical', 'cancellous'):
        doc['materials'][m] = {k: v * 1e-3 for k, v in doc['materials'][m].items()}
    path = tmp_path / 'soft.yaml'
    path.write_text(yaml.safe_dump(doc))
    out = tmp_path / 'o'
    r = run('hexabio', 'study', 'bone-graft', '--out', out, '--specimen-file', path,
            '--n-intact', '2', '--n-treated', '2', '--directions', 'x', timeout=300)
    assert r.returncode == 1, r.stdout[-2000:] + r.stderr[-2000:]
    assert 'invalid' in r.stderr.splitlines()[-1] and 'target' in r.stderr
    result = json.loads((out / 'bone_graft.json').read_text())
    assert result['valid'] is False
    assert 'no statistics' in result['summary']['x']['error']  # the invalid ones left out


def test_a_load_short_of_its_target_is_named():
    assert bg.load_shortfall('x', 100.0, [-99.0, 100.5]) == ''
    assert bg.load_shortfall('z', -500.0, [-497.0, 1.0]) == ''
    assert '50 N of its 100 N' in bg.load_shortfall('x', 100.0, [-50.0, 100.0])
    assert 'z load reached 300 N' in bg.load_shortfall('z', -500.0, [-300.0, 0.0])
