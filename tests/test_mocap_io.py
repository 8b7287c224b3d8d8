"""Mocap I/O: C3D (ezc3d) and CSV marker tables round-trip in metres with gaps and events,
mislabelled units and malformed files are refused naming the file, line, column or marker,
and gap filling interpolates short interior gaps and refuses the others."""

import re

import ezc3d
import numpy as np
import pytest

from hexabio_biomech.mocap import (
    fill_gaps,
    MarkerData,
    MocapError,
    read_c3d,
    read_landmarks_csv,
    read_marker_csv,
    write_c3d,
    write_landmarks_csv,
    write_marker_csv,
)

LABELS = ('RS', 'US', 'L4_sup', 'L5')
EVENTS = (('cycle', 0.5), ('Foot Strike', 1.23), ('cycle', 1.5))


def random_data(n_frames=200, rate=100.0, seed=0):
    """Random markers (m) within a lab volume, with gaps in three of them."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-0.5, 0.5, (n_frames, len(LABELS), 3)) + [0.1, 0.2, 1.0]
    points[10:15, 1] = np.nan
    points[50, 2] = np.nan
    points[-3:, 3] = np.nan
    return MarkerData(LABELS, rate, points, first_frame=7, events=EVENTS)


def smooth_data(n_frames=300, rate=100.0):
    """Two markers on smooth 20 mm trajectories."""
    t = np.arange(n_frames) / rate
    a = np.stack([0.02 * np.sin(2 * np.pi * t), 0.02 * np.cos(3 * t), 0.5 + 0.01 * t], axis=1)
    return MarkerData(('A', 'B'), rate, np.stack([a, a + 0.1], axis=1))


def with_gap(data, name, start, stop):
    points = data.points.copy()
    points[start:stop, data.labels.index(name)] = np.nan
    return data.with_points(points)


def assert_same(got, want, tol):
    assert got.labels == want.labels
    assert got.rate == want.rate
    assert got.first_frame == want.first_frame
    np.testing.assert_array_equal(np.isnan(got.points), np.isnan(want.points))
    np.testing.assert_allclose(got.points, want.points, rtol=0, atol=tol, equal_nan=True)
    assert [label for label, _ in got.events] == [label for label, _ in want.events]
    np.testing.assert_allclose([t for _, t in got.events], [t for _, t in want.events],
                               rtol=0, atol=1e-5)


def raw_c3d(path, points, units, rate=100.0):
    """A C3D written with ezc3d directly: points (n_frames, n, 3) as stored; units None: none."""
    c3d = ezc3d.c3d()
    c3d['parameters']['POINT']['RATE']['value'] = [rate]
    c3d['parameters']['POINT']['LABELS']['value'] = [f'M{j}' for j in range(points.shape[1])]
    if units is not None:
        c3d['parameters']['POINT']['UNITS']['value'] = [units]
    c3d['data']['points'] = np.concatenate(
        [points.transpose(2, 1, 0), np.ones((1,) + points.shape[1::-1])])
    c3d.write(str(path))
    return path


# MarkerData


def test_marker_data_validates_and_copies():
    data = random_data()
    assert data.n_frames == 200 and data.points.shape == (200, 4, 3)
    np.testing.assert_allclose(data.time[[0, 1, 199]], [0.0, 0.01, 1.99])
    with pytest.raises(ValueError):
        data.points[0, 0, 0] = 1.0
    source = np.zeros((2, 1, 3))
    copy = MarkerData(('A',), 100, source)
    source[0, 0, 0] = 1.0
    assert copy.points[0, 0, 0] == 0.0
    with pytest.raises(MocapError, match='repeated: A'):
        MarkerData(('A', 'A'), 100, np.zeros((2, 2, 3)))
    with pytest.raises(MocapError, match=r'\(n_frames, 2, 3\)'):
        MarkerData(('A', 'B'), 100, np.zeros((2, 3, 3)))
    with pytest.raises(MocapError, match='rate'):
        MarkerData(('A',), 0.0, np.zeros((2, 1, 3)))
    partial = np.zeros((4, 1, 3))
    partial[2, 0, 1] = np.nan
    with pytest.raises(MocapError, match="marker 'A' frame 2"):
        MarkerData(('A',), 100, partial)


def test_gaps_subset_and_missing_markers(tmp_path):
    path = tmp_path / 'trial.c3d'
    write_c3d(path, random_data())
    data = read_c3d(path)
    assert data.source == str(path)
    assert data.gaps() == {'US': [(10, 15)], 'L4_sup': [(50, 51)], 'L5': [(197, 200)]}
    sub = data.subset(['L5', 'RS'])
    assert sub.labels == ('L5', 'RS')
    np.testing.assert_array_equal(sub.marker('RS'), data.marker('RS'))

    with pytest.raises(MocapError, match=rf"marker 'XX' not in {re.escape(str(path))} "
                                         r"\(has: RS, US, L4_sup, L5\)"):
        data.marker('XX')
    data.require(['RS'])
    with pytest.raises(MocapError) as error:
        data.require(['RS', 'XX', 'US', 'YY'])
    message = str(error.value)
    assert str(path) in message and "'XX'" in message and "'YY'" in message
    assert "marker 'US' not seen in frames 10-14 (0.1-0.14 s)" in message
    assert "'RS'" not in message
    with pytest.raises(MocapError, match="marker 'L4_sup' not seen in frame 50 "):
        data.require('L4_sup')


# C3D


def test_c3d_round_trip(tmp_path):
    data = random_data()
    path = tmp_path / 'trial.c3d'
    write_c3d(path, data)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['trial.c3d']
    back = read_c3d(path)
    assert_same(back, data, tol=1e-6)
    assert back.events[1] == ('Foot Strike', pytest.approx(1.23, abs=1e-5))

    # what is in the file: millimetres, invalid samples flagged by a negative residual, event
    # times counted from the start of the capture (first_frame 7 at 100 Hz: +0.07 s).
    raw = ezc3d.c3d(str(path))
    assert raw['parameters']['POINT']['UNITS']['value'] == ['mm']
    np.testing.assert_allclose(raw['data']['points'][:3, 0, :].T, data.marker('RS') * 1e3,
                               atol=1e-3)
    assert raw['data']['meta_points']['residuals'][0, 1, 10] < 0
    assert raw['header']['points']['first_frame'] == 7
    minutes, seconds = raw['parameters']['EVENT']['TIMES']['value'][:, 0]
    assert 60 * minutes + seconds == pytest.approx(0.57, abs=1e-6)


def test_c3d_in_metres_and_long_event_times(tmp_path):
    data = MarkerData(LABELS, 250.0, random_data().points, events=(('late', 125.25),))
    write_c3d(tmp_path / 'm.c3d', data, units='m')
    back = read_c3d(tmp_path / 'm.c3d')
    assert_same(back, data, tol=1e-6)
    raw = ezc3d.c3d(str(tmp_path / 'm.c3d'))
    assert raw['parameters']['POINT']['UNITS']['value'] == ['m']
    np.testing.assert_allclose(raw['data']['points'][:3, 0, :].T, data.marker('RS'), atol=1e-6)
    np.testing.assert_allclose(raw['parameters']['EVENT']['TIMES']['value'][:, 0], [2, 5.25])


def test_c3d_units_checked(tmp_path):
    data = random_data()
    # data in mm labelled m: coordinates of hundreds of "metres"
    write_c3d(tmp_path / 'mm_as_m.c3d', data.with_points(data.points * 1e3), units='m')
    with pytest.raises(MocapError, match=r'mm_as_m\.c3d: coordinates reach .* m with '
                                         r"POINT:UNITS 'm'.*look like mm.*check POINT:UNITS"):
        read_c3d(tmp_path / 'mm_as_m.c3d')
    # data in m labelled mm: everything within a millimetre of the origin
    write_c3d(tmp_path / 'm_as_mm.c3d', data.with_points(data.points * 1e-3), units='mm')
    with pytest.raises(MocapError, match='look like metres labelled mm; check POINT:UNITS'):
        read_c3d(tmp_path / 'm_as_mm.c3d')

    points_mm = data.points[:, :2] * 1e3
    raw_c3d(tmp_path / 'no_units.c3d', points_mm, None)
    with pytest.raises(MocapError, match=r'no_units\.c3d: POINT:UNITS is missing'):
        read_c3d(tmp_path / 'no_units.c3d')
    np.testing.assert_allclose(read_c3d(tmp_path / 'no_units.c3d', units='mm').points,
                               data.points[:, :2], atol=1e-6)
    with pytest.raises(MocapError, match=r"look like mm.*check units='m' \(POINT:UNITS missing\)"):
        read_c3d(tmp_path / 'no_units.c3d', units='m')
    raw_c3d(tmp_path / 'odd_units.c3d', points_mm, 'inch')
    with pytest.raises(MocapError, match="POINT:UNITS is 'inch'"):
        read_c3d(tmp_path / 'odd_units.c3d')
    with pytest.raises(MocapError, match="units='m' disagrees with POINT:UNITS 'mm'"):
        read_c3d(_written(tmp_path / 'mm.c3d', data), units='m')
    with pytest.raises(MocapError, match="units 'ft' not one of mm, cm, m"):
        read_c3d(tmp_path / 'no_units.c3d', units='ft')


def _written(path, data):
    write_c3d(path, data)
    return path


def test_c3d_negative_residual_is_not_seen_and_bad_file(tmp_path):
    points = np.full((5, 1, 3), 100.0)
    path = raw_c3d(tmp_path / 'res.c3d', points, 'mm')
    c3d = ezc3d.c3d(str(path))
    c3d['data']['meta_points']['residuals'][0, 0, 3] = -1.0
    c3d.write(str(path))
    data = read_c3d(path)
    assert data.gaps() == {'M0': [(3, 4)]}
    np.testing.assert_allclose(data.points[0, 0], [0.1, 0.1, 0.1])

    (tmp_path / 'junk.c3d').write_bytes(b'not a c3d file at all' * 10)
    with pytest.raises(MocapError, match=r'junk\.c3d: not a readable C3D file'):
        read_c3d(tmp_path / 'junk.c3d')
    with pytest.raises(FileNotFoundError):
        read_c3d(tmp_path / 'absent.c3d')


# gap filling


def test_fill_gaps_fills_a_short_interior_gap():
    truth = smooth_data()
    gappy = with_gap(with_gap(truth, 'A', 100, 105), 'B', 0, 2)
    filled, gaps = fill_gaps(gappy, names=['A'])
    assert gaps == {'A': [(100, 105)]}
    assert np.abs(filled.marker('A') - truth.marker('A')).max() < 0.05e-3
    np.testing.assert_array_equal(filled.marker('B'), gappy.marker('B'))  # not asked for
    assert filled.gaps() == {'B': [(0, 2)]}
    assert fill_gaps(truth)[1] == {}


def test_fill_gaps_refuses_long_and_edge_gaps():
    long_gap = with_gap(smooth_data(), 'A', 100, 120)  # 0.2 s > 0.1 s
    with pytest.raises(MocapError, match=r"marker 'A' not seen in frames 100-119 "
                                         r'\(1-1\.19 s\): 0\.2 s is longer than max_gap 0\.1 s'):
        fill_gaps(long_gap)
    assert fill_gaps(long_gap, max_gap=0.2)[1] == {'A': [(100, 120)]}

    for start, stop, edge in ((0, 3, 'first'), (297, 300, 'last')):
        edge_gap = with_gap(smooth_data(), 'B', start, stop)
        with pytest.raises(MocapError, match=rf"marker 'B' not seen in frames {start}-{stop - 1}"
                                             rf'.*touches the {edge} frame'):
            fill_gaps(edge_gap)
    with pytest.raises(MocapError, match="marker 'C' not in"):
        fill_gaps(smooth_data(), names=['C'])


# CSV marker tables


def test_marker_csv_round_trip(tmp_path):
    data = random_data()
    for units in ('mm', 'm'):
        path = tmp_path / f'trial_{units}.csv'
        write_marker_csv(path, data, units=units)
        back = read_marker_csv(path)
        assert_same(back, data, tol=1e-9)
        assert back.events == data.events and back.source == str(path)
    lines = (tmp_path / 'trial_mm.csv').read_text().splitlines()
    assert lines[:4] == ['# hexabio marker table v1', '# rate_hz: 100.0', '# units: mm',
                         '# first_frame: 7']
    assert lines[4] == '# event: cycle, 0.5'
    assert lines[7].startswith('frame,time,RS_x,RS_y,RS_z,US_x,US_y,US_z,L4_sup_x,')
    assert lines[8 + 10].split(',')[5:8] == ['', '', '']  # US not seen in frame 10
    x_mm = float(lines[8].split(',')[2])
    assert x_mm == pytest.approx(data.points[0, 0, 0] * 1e3, abs=1e-6)


def test_marker_csv_units_checked(tmp_path):
    data = random_data()
    write_marker_csv(tmp_path / 'a.csv', data.with_points(data.points * 1e3), units='m')
    with pytest.raises(MocapError, match=r"look like mm.*check '# units:' \(line 3\)"):
        read_marker_csv(tmp_path / 'a.csv')
    write_marker_csv(tmp_path / 'b.csv', data.with_points(data.points * 1e-3), units='mm')
    with pytest.raises(MocapError, match='look like metres labelled mm'):
        read_marker_csv(tmp_path / 'b.csv')


def _edit(lines, n, fn):
    """Apply fn to line n (1-based)."""
    lines = list(lines)
    lines[n - 1] = fn(lines[n - 1])
    return lines


def _cell(line, k, value):
    cells = line.split(',')
    cells[k] = value
    return ','.join(cells)


# line 8 is the header, 9.. the frames 0..; columns: 1 frame, 2 time, 3-5 RS, 6-8 US, ...
CSV_ERRORS = {
    'no rate line': (lambda ls: [ls[0]] + ls[2:], r"no '# rate_hz: \.\.\.' line"),
    'bad rate': (lambda ls: _edit(ls, 2, lambda s: '# rate_hz: fast'),
                 r"line 2: rate_hz 'fast' is not a number > 0"),
    'no units line': (lambda ls: ls[:2] + ls[3:], r"no '# units: \.\.\.' line"),
    'bad units': (lambda ls: _edit(ls, 3, lambda s: '# units: in'),
                  r"line 3: units 'in' not one of mm, cm, m"),
    'wrong tag': (lambda ls: ['# some other table'] + ls[1:],
                  r"line 1: expected '# hexabio marker table v1'"),
    'bad event': (lambda ls: _edit(ls, 5, lambda s: '# event: cycle'), 'line 5: expected'),
    'bad triplet': (lambda ls: _edit(ls, 8, lambda s: s.replace('RS_y', 'RS_q')),
                    r"line 8, column 4: expected 'RS_y', got 'RS_q'"),
    'short triplet': (lambda ls: _edit(ls, 8, lambda s: s.rsplit(',', 1)[0]),
                      r"line 8, column 14: expected 'L5_z', got 'no column'"),
    'bad first columns': (lambda ls: _edit(ls, 8, lambda s: s.replace('time', 't', 1)),
                          'line 8: the header must start with frame,time'),
    'short row': (lambda ls: _edit(ls, 20, lambda s: s.rsplit(',', 1)[0]),
                  'line 20: 13 cells, the header has 14'),
    'non-numeric': (lambda ls: _edit(ls, 30, lambda s: _cell(s, 4, '1.2.3')),
                    r"line 30, column 5 \(RS_z\): '1.2.3' is not a finite number"),
    'nan text': (lambda ls: _edit(ls, 31, lambda s: _cell(s, 2, 'nan')),
                 r"line 31, column 3 \(RS_x\): 'nan' is not a finite number"),
    'partial marker': (lambda ls: _edit(ls, 40, lambda s: _cell(s, 3, '')),
                       "line 40: marker 'RS' has only some of x, y, z"),
    'frame skipped': (lambda ls: ls[:50] + ls[51:], r'line 51: frame 43, expected 42'),
    'time off': (lambda ls: _edit(ls, 60, lambda s: _cell(s, 1, '0.52')),
                 r'line 60: time 0.52 s is not frame / rate = 0.51 s'),
}


@pytest.mark.parametrize('case', CSV_ERRORS)
def test_marker_csv_errors_name_the_line(tmp_path, case):
    good = tmp_path / 'good.csv'
    write_marker_csv(good, random_data())
    read_marker_csv(good)
    edit, message = CSV_ERRORS[case]
    bad = tmp_path / 'bad.csv'
    bad.write_text('\n'.join(edit(good.read_text().splitlines())) + '\n')
    with pytest.raises(MocapError, match=rf'{re.escape(str(bad))}: .*{message}'):
        read_marker_csv(bad)


# landmarks


def test_landmarks_round_trip(tmp_path):
    landmarks = {'L4_sup_ant': [0.0125, -0.00325, 0.101], 'L4_inf_post': np.array([-0.02, 0, 0.3])}
    path = tmp_path / 'landmarks.csv'
    write_landmarks_csv(path, landmarks, 'ct')
    back, frame = read_landmarks_csv(path)
    assert frame == 'ct' and list(back) == list(landmarks)
    for name, value in landmarks.items():
        np.testing.assert_allclose(back[name], value, rtol=0, atol=1e-12)
    assert path.read_text().splitlines()[:5] == [
        '# hexabio landmarks v1', '# frame: ct', '# units: mm', 'name,x,y,z',
        'L4_sup_ant,12.500000,-3.250000,101.000000']
    write_landmarks_csv(tmp_path / 'm.csv', landmarks, 'specimen', units='m')
    back, frame = read_landmarks_csv(tmp_path / 'm.csv')
    assert frame == 'specimen'
    np.testing.assert_allclose(back['L4_inf_post'], [-0.02, 0, 0.3], rtol=0, atol=1e-12)
    with pytest.raises(MocapError, match="landmark 'x': needs 3 finite coordinates"):
        write_landmarks_csv(tmp_path / 'bad.csv', {'x': [0, np.nan, 0]}, 'ct')


@pytest.mark.parametrize('text, message', [
    ('# frame: ct\n# units: mm\nname,x,y,z\nA,1,2,3\nB,1,2,3\nA,4,5,6\n',
     r"line 7: landmark 'A' repeated \(first on line 5\)"),
    ('# units: mm\nname,x,y,z\nA,1,2,3\n', r"no '# frame: \.\.\.' line"),
    ('# frame: ct\nname,x,y,z\nA,1,2,3\n', r"no '# units: \.\.\.' line"),
    ('# frame: c t\n# units: mm\nname,x,y,z\n', "line 2: the frame must be one word"),
    ('# frame: ct\n# units: mm\nname,x,y\nA,1,2\n', 'line 4: the header must be name,x,y,z'),
    ('# frame: ct\n# units: mm\nname,x,y,z\nA,1,,3\n', "line 5: landmark 'A' has no y"),
    ('# frame: ct\n# units: mm\nname,x,y,z\nA,1,inf,3\n',
     r"line 5, column 3 \(y\): 'inf' is not a finite number"),
])
def test_landmarks_errors_name_the_line(tmp_path, text, message):
    path = tmp_path / 'landmarks.csv'
    path.write_text('# hexabio landmarks v1\n' + text)
    with pytest.raises(MocapError, match=rf'{re.escape(str(path))}: {message}'):
        read_landmarks_csv(path)
