from setuptools import find_packages, setup

package_name = 'ftc_recorder'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/ftc_recorder.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FTC maintainers',
    maintainer_email='eng@example.com',
    description='Recorder node: every topic of the graph into a rosbag2 bag in MCAP storage '
                '(ros2 bag record -s mcap), with the run metadata.',
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'ftc_recorder = ftc_recorder.recorder_node:main',
    ]},
)
