from glob import glob

from setuptools import find_packages, setup

package_name = 'hexabio_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['**/*.yaml',  # rig, protocol and config files
                                 'console/static/*']},  # the console's page
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='hexabio maintainers',
    maintainer_email='maintainers@users.noreply.hexabio.example',
    description='Command line, graph launcher and trial tools of the hexabio rig.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'hexabio = hexabio_bringup.cli:main',
            'recorder = hexabio_bringup.nodes.recorder_node:main',
            'console = hexabio_bringup.nodes.console_node:main',
            'foxglove_bridge = hexabio_bringup.nodes.foxglove_bridge_node:main',
        ],
    },
)
