from setuptools import find_packages, setup

package_name = 'hexabio_biomech'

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
    description="Human-motion library: anatomy, motion capture, JCS, in-vivo pipeline.",
    license='Apache-2.0',
)
