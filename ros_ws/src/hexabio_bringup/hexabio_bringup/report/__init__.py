"""What a trial measured: its report, plots, validity and the comparison of two reports.

The modules: trial_report, plots, validity and compare.
"""
