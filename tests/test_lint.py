"""The code stays as clean as it is: ruff (ruff.toml: 99 columns, pycodestyle, pyflakes, import
order, docstring quotes) finds nothing in the packages, the tests and the tools."""
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    result = subprocess.run(
        [sys.executable, '-m', 'ruff', 'check', '--no-cache', '--output-format', 'concise',
         'ros_ws/src', 'tests', 'tools'], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
