"""Run commands in the test process's environment (venv, workspace overlay, ROS domain)."""

import os
from pathlib import Path
import subprocess
import sys

REPO = Path(__file__).resolve().parents[2]
HELPERS = Path(__file__).resolve().parent


def run(*args, timeout=60, env=None):
    """Run a command from the repo top, in env (default: this process's environment);
    returns the CompletedProcess with text output."""
    return subprocess.run([str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO, env=os.environ.copy() if env is None else env)


def run_python(code, timeout=60):
    """Run ``python -c code`` with this interpreter (the venv's)."""
    return run(sys.executable, '-c', code, timeout=timeout)


def start(log_path, *args):
    """Start a background command, output to log_path; returns the Popen."""
    with open(log_path, 'w') as log:
        return subprocess.Popen([str(a) for a in args], stdout=log, stderr=subprocess.STDOUT,
                                text=True, cwd=REPO, env=os.environ.copy())


def stop(process, timeout=10):
    """Terminate a process and wait for it, killing it if it does not end in time."""
    process.terminate()
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
