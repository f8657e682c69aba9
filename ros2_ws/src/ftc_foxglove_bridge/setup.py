from setuptools import find_packages, setup

package_name = 'ftc_foxglove_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/ftc_foxglove_bridge.yaml']),
    ],
    install_requires=['setuptools', 'foxglove-sdk'],
    zip_safe=True,
    maintainer='FTC maintainers',
    maintainer_email='eng@example.com',
    description='Foxglove bridge node: the running graph live in Foxglove (the Foxglove '
                'WebSocket protocol, ros2msg schemas, raw CDR, the injector and controller '
                'services).',
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'ftc_foxglove_bridge = ftc_foxglove_bridge.bridge_node:main',
    ]},
)
