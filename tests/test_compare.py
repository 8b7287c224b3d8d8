"""hexabio_bringup.report.compare: what counts as the same figure in two reports."""

from hexabio_bringup.report.compare import report_differences


def test_rounding_of_a_zero_figure_is_not_a_difference():
    # a peak of an axis that does not move: zero but for rounding (a graph run once gave
    # 2.7e-17 against the offline 3.0e-17, a 10 % relative difference)
    a = {'command_vs_protocol_peak': {'y': 3.0e-17}}
    b = {'command_vs_protocol_peak': {'y': 2.7e-17}}
    assert report_differences(a, b, 1e-9) == []


def test_figures_still_differ_beyond_either_tolerance():
    assert report_differences({'x': 1.0}, {'x': 1.0 + 3e-9}, 1e-9) != []
    assert report_differences({'x': 0.0}, {'x': 2e-12}, 1e-9) != []
    assert report_differences({'x': [1.0, 2.0]}, {'x': [1.0, 2.0 + 1e-6]}, 1e-9) != []
    assert report_differences({'x': 1e-6}, {'x': 1e-6 + 1e-12 / 2}, 1e-9,
                              atol=0.0) != []
