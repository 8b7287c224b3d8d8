from setuptools import find_packages, setup

package_name = 'hexabio_studies'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['**/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='hexabio maintainers',
    maintainer_email='maintainers@users.noreply.hexabio.example',
    description="The thesis's tables and figures on the simulated rig.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'stiffness_report = hexabio_studies.stiffness_report:main',
        ],
        # the studies' subcommands of the `hexabio` command (hexabio_bringup.cli)
        'hexabio.commands': ['studies = hexabio_studies.commands:COMMANDS'],
    },
)
