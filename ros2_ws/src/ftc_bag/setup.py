from setuptools import find_packages, setup

package_name = 'ftc_bag'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FTC maintainers',
    maintainer_email='eng@example.com',
    description='rosbag2 MCAP bags without rclpy: layout, metadata, message definitions, '
                'reading, writing, recovery and the replay plan.',
    license='Apache-2.0',
)
