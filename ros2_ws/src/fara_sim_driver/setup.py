from setuptools import find_packages, setup

package_name = 'fara_sim_driver'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/fara_sim_driver.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FTC maintainers',
    maintainer_email='eng@example.com',
    description='Simulated 500 Hz FARA-AT2 joint driver: plant, friction, encoders, actuator faults and drive safety.',
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'fara_sim_driver = fara_sim_driver.driver_node:main',
    ]},
)
