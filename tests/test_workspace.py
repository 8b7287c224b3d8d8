"""The workspace: every package is built, every console script starts, and the pure cores
import no rclpy."""

from concurrent.futures import ThreadPoolExecutor
import importlib.metadata
import os
import shlex
import sys

import pytest

from helpers.processes import REPO, run, run_python

SRC = REPO / 'ros_ws' / 'src'
INSTALL = REPO / 'ros_ws' / 'install'
SITE_PACKAGES = f'lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages'
PACKAGES = sorted(path.parent.name for path in SRC.glob('*/package.xml'))
# Packages whose modules are pure cores, except node files (*_node.py, a nodes/ subpackage).
CORE_PACKAGES = ['hexabio_control', 'hexabio_kinematics', 'hexabio_preload', 'hexabio_sim']


def console_scripts(package):
    """Names of the console scripts declared by the installed distribution of package."""
    site_packages = INSTALL / package / SITE_PACKAGES
    return sorted(entry_point.name
                  for dist in importlib.metadata.distributions(path=[str(site_packages)])
                  for entry_point in dist.entry_points
                  if entry_point.group == 'console_scripts')


def core_modules(package):
    """Dotted names of the package's modules, node files left out."""
    for path in sorted((SRC / package / package).rglob('*.py')):
        parts = path.relative_to(SRC / package).with_suffix('').parts
        if path.name.endswith('_node.py') or 'nodes' in parts[1:-1] or parts[-1] == '__main__':
            continue
        yield '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


SCRIPTS = [(package, script) for package in PACKAGES for script in console_scripts(package)]


@pytest.mark.parametrize('package', PACKAGES)
def test_package_is_built(install_dir, package):
    assert (install_dir / package / 'share' / package / 'package.xml').is_file()


@pytest.mark.parametrize('package', [p for p in PACKAGES if (SRC / p / 'setup.py').is_file()])
def test_every_file_of_the_python_package_is_installed(install_dir, package):
    # Data files (rigs, protocols, configs) ship only when setup.py's package_data names them.
    source = SRC / package / package
    installed = install_dir / package / SITE_PACKAGES / package
    missing = [str(path.relative_to(source)) for path in sorted(source.rglob('*'))
               if path.is_file() and '__pycache__' not in path.parts
               and not (installed / path.relative_to(source)).is_file()]
    assert missing == []


@pytest.mark.parametrize('package, script', SCRIPTS, ids=[f'{p}/{s}' for p, s in SCRIPTS])
def test_console_script_starts(install_dir, package, script):
    executable = install_dir / package / 'lib' / package / script
    assert os.access(executable, os.X_OK), f'{executable} is missing or not executable'
    result = run(executable, '--help')
    assert result.returncode == 0, f'{script} --help failed:\n{result.stderr}'
    assert 'usage' in result.stdout.lower(), f'{script} --help printed no usage'


@pytest.mark.parametrize('package', [p for p in CORE_PACKAGES if p in PACKAGES])
def test_core_modules_do_not_import_rclpy(install_dir, package):
    def check(module):  # each module in a fresh interpreter: sys.modules tells what it loads
        result = run_python(f"import importlib, sys; importlib.import_module('{module}'); "
                            "sys.exit('imports rclpy' if 'rclpy' in sys.modules else 0)")
        return result.returncode and (result.stderr.strip().splitlines() or ['failed'])[-1]

    modules = list(core_modules(package))
    with ThreadPoolExecutor(os.cpu_count()) as pool:
        failures = {m: error for m, error in zip(modules, pool.map(check, modules)) if error}
    assert failures == {}


def test_env_sh_gives_python_the_ros_and_workspace_libraries(install_dir):
    # A shell started by a venv python inherits the wheels' bootstrap guard; here it has lost
    # the LD_LIBRARY_PATH that came with it. The generated message libraries have no RPATH.
    env = {k: v for k, v in os.environ.items() if k != 'LD_LIBRARY_PATH'}
    env['_ROS_WHEELS_BOOTSTRAP_COMPLETE'] = '1'
    code = ('import rclpy; from hexabio_msgs.msg import Fault; rclpy.init(); '
            "rclpy.create_node('env_check').create_publisher(Fault, 'env_check', 1)")
    result = run('bash', '-c', f'source tools/env.sh && python -c {shlex.quote(code)}', env=env)
    assert result.returncode == 0, result.stderr
