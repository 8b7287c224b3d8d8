"""Package metadata a lab's tools read: every import of a package's Python files is a declared
dependency under the rosdep key rosdep resolves it by (and no declared one is unused), every key
exists (rosdistro or tools/rosdep.yaml), the message package declares what its messages use,
and the license is real and the same everywhere."""

import ast
from collections import defaultdict
import hashlib
import importlib.metadata
import re
import sys

from catkin_pkg.package import parse_package
import pytest
import yaml

from helpers.processes import REPO

SRC = REPO / 'ros_ws' / 'src'
PYTHON_PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'setup.py').is_file())
WORKSPACE = sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').is_file())
LOCAL_KEYS = REPO / 'tools' / 'rosdep.yaml'

# The sha256 of https://www.apache.org/licenses/LICENSE-2.0.txt, the unmodified text.
APACHE_2_0_SHA256 = 'cfc7749b96f63bd31c3c42b5c471bf756814053e847c10f3eb003417bc523d30'

# Third-party import -> rosdep key. Keys named as ros/rosdistro names them (rosdep/base.yaml,
# python.yaml; ROS packages by their own name in jazzy/distribution.yaml). A `-pip` key is
# installed with pip: rosdistro has python3-filterpy-pip and python3-rosbags-pip; the rest are
# defined in tools/rosdep.yaml because rosdistro has no key for them.
MODULE_KEYS = {
    'ezc3d': 'python3-ezc3d-pip',
    'filterpy': 'python3-filterpy-pip',
    'foxglove': 'python3-foxglove-sdk-pip',
    'lz4': 'python3-lz4-pip',
    'matplotlib': 'python3-matplotlib',
    'mcap': 'python3-mcap-pip',
    'numba': 'python3-numba',
    'numpy': 'python3-numpy',
    'osqp': 'python3-osqp-pip',
    'plotly': 'python3-plotly-pip',  # the console serves its plotly.min.js
    'pinocchio': 'pinocchio',  # the ROS package (its Python bindings); the `pin` wheel on PyPI
    'proxsuite': 'proxsuite',  # the ROS package, as pinocchio
    'pydantic': 'python3-pydantic',
    'pytest': 'python3-pytest',
    'rosbags': 'python3-rosbags-pip',
    'ruamel': 'python3-ruamel.yaml',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'zstandard': 'python3-zstandard-pip',
}
# ROS 2 packages imported under their own name (rosdep resolves them from the distribution).
ROS_PACKAGES = {
    'ament_index_python', 'builtin_interfaces', 'diagnostic_msgs', 'geometry_msgs', 'launch',
    'launch_ros', 'rcl_interfaces', 'rclpy', 'rosgraph_msgs', 'sensor_msgs', 'std_msgs',
    'std_srvs', 'visualization_msgs',
}
# rosdep keys checked to exist in ros/rosdistro at 8468e88 (2026-08-22): python.yaml keys, and
# packages released in jazzy/distribution.yaml.
ROSDISTRO_KEYS = {
    'python3-filterpy-pip', 'python3-matplotlib', 'python3-numba', 'python3-numpy',
    'python3-pydantic', 'python3-pytest', 'python3-rosbags-pip', 'python3-ruamel.yaml',
    'python3-scipy', 'python3-yaml',
    'ament_cmake', 'pinocchio', 'proxsuite', 'rosidl_default_generators',
    'rosidl_default_runtime',
} | ROS_PACKAGES
# rosdistro's own pip keys and the PyPI distribution each installs.
ROSDISTRO_PIP = {'python3-filterpy-pip': ['filterpy'], 'python3-rosbags-pip': ['rosbags']}
# Declared but never imported by design.
NOT_IMPORTED = {'python3-pytest'}  # the tests that need it live in tests/, not in a package


def python_files(package):
    """The package's Python files (its modules, nodes, launch files), without setup.py."""
    root = SRC / package
    return sorted(f for f in root.rglob('*.py') if f != root / 'setup.py')


def imported_modules(path):
    """The top-level names of the absolute imports in one file."""
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name.partition('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield node.module.partition('.')[0]


def required_keys(package):
    """{rosdep key: files that import it} for one package; a module with no known key fails."""
    keys = defaultdict(set)
    for path in python_files(package):
        for module in imported_modules(path):
            if module in sys.stdlib_module_names or module == package:
                continue
            if module in WORKSPACE or module in ROS_PACKAGES:
                key = module
            elif module in MODULE_KEYS:
                key = MODULE_KEYS[module]
            else:
                pytest.fail(f'{path.relative_to(REPO)} imports {module!r}, which has no rosdep '
                            'key here: add it to MODULE_KEYS (and tools/rosdep.yaml if '
                            'rosdistro has none) and to package.xml')
            keys[key].add(str(path.relative_to(SRC / package)))
    return keys


def manifest(package):
    return parse_package(str(SRC / package / 'package.xml'))


def run_keys(package):
    """The keys a package declares for run time (exec_depend and depend)."""
    return {d.name for d in manifest(package).exec_depends}


def local_keys():
    return yaml.safe_load(LOCAL_KEYS.read_text())


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_every_import_is_a_declared_run_dependency(package):
    missing = {k: sorted(files) for k, files in required_keys(package).items()
               if k not in run_keys(package)}
    assert not missing, (f'{package}/package.xml lacks <exec_depend> for what these files '
                         f'import: {missing}')


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_no_declared_run_dependency_is_unused(package):
    unused = run_keys(package) - set(required_keys(package)) - NOT_IMPORTED
    assert not unused, f'{package}/package.xml declares what none of its files imports: {unused}'


def test_the_scan_sees_imports_inside_functions_and_submodules(tmp_path):
    """The parser behind the two tests above: lazy imports count, relative ones do not."""
    path = tmp_path / 'x.py'
    path.write_text('import os.path\nfrom scipy.linalg import expm\nfrom . import sibling\n'
                    'def f():\n    import rosbags.highlevel\n    from osqp import OSQP\n')
    assert list(imported_modules(path)) == ['os', 'scipy', 'rosbags', 'osqp']


def test_every_dependency_key_exists():
    local = local_keys()
    unknown = {}
    for package in WORKSPACE:
        m = manifest(package)
        declared = {d.name for d in m.buildtool_depends + m.build_depends + m.exec_depends
                    + m.test_depends + m.build_export_depends}
        bad = declared - ROSDISTRO_KEYS - set(local) - set(WORKSPACE)
        if bad:
            unknown[package] = sorted(bad)
    assert not unknown, f'rosdep cannot resolve these keys: {unknown}'
    assert not set(local) & ROSDISTRO_KEYS, 'tools/rosdep.yaml redefines a rosdistro key'


def test_pip_keys_install_the_distributions_that_provide_the_modules():
    """Each -pip key installs the PyPI distribution the venv imports the module from, and that
    distribution is one of tools/requirements.in's: a lab's rosdep installs what we test."""
    providers = importlib.metadata.packages_distributions()
    requirements = {re.split(r'[=<>~!\[ ]', line, maxsplit=1)[0].lower()
                    for line in (REPO / 'tools' / 'requirements.in').read_text().splitlines()
                    if line.strip() and not line.startswith('#')}
    pip = dict(ROSDISTRO_PIP)
    for key, rule in local_keys().items():
        assert key.endswith('-pip'), f'tools/rosdep.yaml: {key} is not named as a pip key'
        per_os = [rule[os_name]['pip']['packages'] for os_name in ('debian', 'ubuntu')]
        assert per_os[0] == per_os[1], f'tools/rosdep.yaml: {key} differs between OSes'
        pip[key] = per_os[0]
    used = set().union(*(required_keys(package) for package in PYTHON_PACKAGES))
    for module, key in MODULE_KEYS.items():
        if key.endswith('-pip') and key in used:
            assert pip[key] == providers[module], (module, key, providers[module])
            assert {p.lower() for p in pip[key]} <= requirements, (key, pip[key])


def test_message_package_declares_what_its_messages_use():
    root = SRC / 'hexabio_msgs'
    used = set()
    for msg in (root / 'msg').glob('*.msg'):
        for line in msg.read_text().splitlines():
            field_type = line.split('#')[0].split()[:1]
            if field_type and '/' in field_type[0]:
                used.add(field_type[0].split('/')[0])
    m = manifest('hexabio_msgs')
    assert used <= {d.name for d in m.build_depends} & {d.name for d in m.exec_depends}, used
    cmake = (root / 'CMakeLists.txt').read_text()
    generate = re.search(r'DEPENDENCIES([^)]*)\)', cmake).group(1).split()
    assert used <= set(generate), f'rosidl_generate_interfaces DEPENDENCIES {generate} ({used})'
    assert {'ament_cmake', 'rosidl_default_generators'} <= {d.name for d in m.buildtool_depends}
    assert 'rosidl_default_runtime' in {d.name for d in m.exec_depends}
    assert [g.name for g in m.member_of_groups] == ['rosidl_interface_packages']


def setup_license(package):
    """The license= keyword of the package's setup() call."""
    tree = ast.parse((SRC / package / 'setup.py').read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, 'id', None) == 'setup']
    (keyword,) = [k for k in calls[0].keywords if k.arg == 'license']
    return ast.literal_eval(keyword.value)


# Upstream packages built in the workspace keep upstream's license (tf2_msgs: ros2/geometry2's
# interface files, not among the PyPI wheels)
UPSTREAM_LICENSES = {'tf2_msgs': ['BSD']}


@pytest.mark.parametrize('package', WORKSPACE)
def test_license_is_apache_2_0_everywhere(package):
    m = manifest(package)
    m.validate()  # catkin_pkg's own checks of a format 3 manifest
    assert [str(lic) for lic in m.licenses] == UPSTREAM_LICENSES.get(package, ['Apache-2.0'])
    if package in PYTHON_PACKAGES:
        assert setup_license(package) == 'Apache-2.0'


def test_license_file_is_the_unmodified_apache_2_0_text():
    text = (REPO / 'LICENSE').read_bytes()
    assert hashlib.sha256(text).hexdigest() == APACHE_2_0_SHA256
