from setuptools import find_packages, setup

package_name = 'ftc_fault_injector'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/ftc_fault_injector.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FTC maintainers',
    maintainer_email='eng@example.com',
    description='Fault-injector node: typed services to inject, clear and list actuator faults (paper Eq. 4-6).',
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'ftc_fault_injector = ftc_fault_injector.injector_node:main',
    ]},
)
