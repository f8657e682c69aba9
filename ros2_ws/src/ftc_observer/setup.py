from glob import glob

from setuptools import find_packages, setup

package_name = 'ftc_observer'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FTC maintainers',
    maintainer_email='eng@example.com',
    description='Extended state observer node: estimates the lumped uncertainties and actuator faults of the FARA-AT2 (paper Eq. 10, 54).',
    license='Apache-2.0',
    entry_points={'console_scripts': ['ftc_observer = ftc_observer.observer_node:main']},
)
