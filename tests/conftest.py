"""Shared test set-up: an isolated, loopback-only ROS graph even when pytest runs on its own.

tools/run-tests sets all of this already; the defaults below only keep a direct
``python -m pytest`` (after ``source tools/env.sh``) off the network and out of ~/.ros.
"""

import atexit
import os
import shutil
import tempfile

import pytest

from helpers.processes import REPO, start, stop

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 101 + 1))
if 'ROS_LOG_DIR' not in os.environ:
    os.environ['ROS_LOG_DIR'] = tempfile.mkdtemp(prefix='hexabio-ros-log-')
    atexit.register(shutil.rmtree, os.environ['ROS_LOG_DIR'], ignore_errors=True)


@pytest.fixture(scope='session')
def install_dir():
    """ros_ws/install, the colcon install space the tests run against."""
    install = REPO / 'ros_ws' / 'install'
    if not (install / 'setup.bash').is_file():
        pytest.fail(f'{install} is not built: run tools/bootstrap.sh (or tools/run-tests)')
    if str(install / 'hexabio_msgs') not in os.environ.get('AMENT_PREFIX_PATH', ''):
        pytest.fail('the workspace is not sourced: source tools/env.sh (or use tools/run-tests)')
    return install


@pytest.fixture
def spawn(tmp_path):
    """spawn(name, *command): a background process, stopped after the test; its output is
    in the ``log`` attribute (a Path)."""
    processes = []

    def spawn_(name, *command):
        log = tmp_path / f'{name}.log'
        process = start(log, *command)
        process.log = log
        processes.append(process)
        return process

    yield spawn_
    for process in processes:
        stop(process)
