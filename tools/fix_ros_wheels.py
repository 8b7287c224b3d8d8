"""Point the ROS wheels' exported CMake files at this interpreter's include directories.

The ros-* wheels are built in a manylinux container, and their exported CMake files
(share/*/cmake/*__rosidl_generator_pyExport.cmake) keep that container's Python and numpy
include directories. CMake rejects an imported target whose include directory does not exist,
so every message package build fails until they name this environment's own directories.

Run it with the venv's python after every (re)install of the wheels. It is idempotent.
"""

import glob
import os
import sys
import sysconfig

import numpy

BUILD_CONTAINER_PREFIX = '/opt/python/'
BUILD_PYTHON_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
BUILD_NUMPY_INCLUDE = '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include'


def main():
    replacements = {
        BUILD_PYTHON_INCLUDE: sysconfig.get_paths()['include'],
        BUILD_NUMPY_INCLUDE: numpy.get_include(),
    }
    for path in replacements.values():
        if not os.path.isdir(path):
            sys.exit(f'fix_ros_wheels: include directory {path} does not exist')
    rewritten, leftovers = 0, []
    for path in sorted(glob.glob(os.path.join(sys.prefix, 'share', '*', 'cmake', '*.cmake'))):
        with open(path) as f:
            text = f.read()
        fixed = text
        for old, new in replacements.items():
            fixed = fixed.replace(old, new)
        if fixed != text:
            with open(path, 'w') as f:
                f.write(fixed)
            rewritten += 1
        if BUILD_CONTAINER_PREFIX in fixed:
            leftovers.append(path)
    if leftovers:
        sys.exit('fix_ros_wheels: unknown build-container paths remain in:\n  '
                 + '\n  '.join(leftovers))
    print(f'fix_ros_wheels: {rewritten} CMake files rewritten', file=sys.stderr)


if __name__ == '__main__':
    main()
