from setuptools import find_packages, setup

package_name = 'ftc_bag_tools'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/ftc_replay.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FTC maintainers',
    maintainer_email='eng@example.com',
    description='Analysing, replaying and recovering MCAP recordings of the FARA-AT2 FTC graph.',
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'ftc_replay = ftc_bag_tools.replay_node:main',
        'ftc_bag_recover = ftc_bag_tools.recover:main',
    ]},
)
