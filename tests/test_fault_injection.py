"""Fault injection schedule for starvation tests: determinism, statistics, validation."""
import math

import numpy as np
import pytest
from scipy import stats

from hexabio_sim.faults import FaultInjection, InjectedFault, NO_FAULT

N = 200_000  # cycles: 200 s at 1 kHz, ~196 blocks


def schedule(fi, n=N, k0=0):
    faults = [fi.at(k) for k in range(k0, k0 + n)]
    return (np.array([f.stall for f in faults]), np.array([f.drop for f in faults]))


def within(p_hat, p, n, sigmas=5.0):
    """p_hat is the binomial fraction of n draws of p, within `sigmas` standard errors."""
    return abs(p_hat - p) <= sigmas * math.sqrt(p * (1 - p) / n)


def test_the_schedule_is_a_function_of_seed_and_cycle():
    a = FaultInjection(0.05, 2e-3, 20e-3, 0.02, seed=7)
    b = FaultInjection(0.05, 2e-3, 20e-3, 0.02, seed=7)
    stall, drop = schedule(a, 5000)
    for k in (4999, 0, 3000, 1023, 1024, 17):  # any order, a second instance: the same
        assert b.at(k) == InjectedFault(stall[k], bool(drop[k]))
        assert a.at(k) == b.at(k)
    other = FaultInjection(0.05, 2e-3, 20e-3, 0.02, seed=8)
    stall8, drop8 = schedule(other, 5000)
    assert not np.array_equal(stall, stall8) and not np.array_equal(drop, drop8)


def test_stalls_and_drops_have_the_asked_statistics():
    p_stall, lo, hi, p_drop = 0.1, 1e-3, 50e-3, 0.03
    stall, drop = schedule(FaultInjection(p_stall, lo, hi, p_drop, seed=3))
    stalled = stall > 0.0
    assert within(stalled.mean(), p_stall, N)
    assert within(drop.mean(), p_drop, N)
    assert within((stalled & drop).mean(), p_stall * p_drop, N)  # independent
    lengths = stall[stalled]
    assert lengths.min() >= lo and lengths.max() <= hi
    assert stats.kstest(lengths, stats.uniform(lo, hi - lo).cdf).pvalue > 1e-3
    # no memory from one cycle to the next (within and across blocks)
    r = np.corrcoef(stalled[:-1], stalled[1:])[0, 1]
    assert abs(r) < 5 / math.sqrt(N)


def test_no_faults_and_certain_faults():
    assert not FaultInjection().active
    assert all(FaultInjection(seed=5).at(k) == NO_FAULT for k in range(3000))
    stall, drop = schedule(FaultInjection(1.0, 4e-3, 4e-3, 1.0), 3000)
    assert np.all(stall == 4e-3) and drop.all()
    stall, drop = schedule(FaultInjection(0.0, 0.0, 1.0, 0.5), 3000)
    assert np.all(stall == 0.0) and drop.any() and not drop.all()


@pytest.mark.parametrize('kwargs, field', [
    (dict(stall_probability=-0.1), 'stall_probability'),
    (dict(stall_probability=1.5), 'stall_probability'),
    (dict(stall_probability=math.nan), 'stall_probability'),
    (dict(stall_probability='0.1'), 'stall_probability'),
    (dict(drop_probability=True), 'drop_probability'),
    (dict(drop_probability=2.0), 'drop_probability'),
    (dict(stall_min=-1e-3), 'stall_min'),
    (dict(stall_min=math.inf, stall_max=math.inf), 'stall_min'),
    (dict(stall_max=math.nan), 'stall_max'),
    (dict(stall_min=5e-3, stall_max=1e-3), 'stall_max'),
    (dict(seed=-1), 'seed'),
    (dict(seed=1.5), 'seed'),
])
def test_bad_parameters_are_refused_naming_the_field(kwargs, field):
    with pytest.raises(ValueError) as err:
        FaultInjection(**kwargs)
    assert str(err.value).startswith(field), str(err.value)


@pytest.mark.parametrize('k', [-1, 1.0, True])
def test_a_cycle_index_must_be_a_natural_number(k):
    with pytest.raises(ValueError, match='^k must'):
        FaultInjection(0.1, 0.0, 1e-3, 0.1).at(k)
