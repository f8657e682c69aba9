from glob import glob

from setuptools import find_packages, setup

package_name = 'ftc_controller'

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
    description='Sliding mode fault-tolerant controller node: PFTC-SMC, AFTC-SMC and AFTC-SSMC (paper Eq. 25, 46-48).',
    license='Apache-2.0',
    entry_points={'console_scripts': ['ftc_controller = ftc_controller.controller_node:main']},
)
