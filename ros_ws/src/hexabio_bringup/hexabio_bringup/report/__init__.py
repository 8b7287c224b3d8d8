"""What a trial measured: its report (trial_report), plots, validity and the comparison of
two reports."""
