from glob import glob

from setuptools import find_packages, setup

package_name = 'hexabio_kinematics'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['**/*.yaml']},  # rig, protocol and config files
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='hexabio maintainers',
    maintainer_email='maintainers@users.noreply.hexabio.example',
    description='Kinematics and stiffness of the hexabio Gough-Stewart platform.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sensing_frame_estimator = hexabio_kinematics.nodes.sensing_frame_estimator_node:main',
            'rig_view = hexabio_kinematics.nodes.rig_view_node:main',
            'kinematics_bench = hexabio_kinematics.bench:main',
        ],
    },
)
