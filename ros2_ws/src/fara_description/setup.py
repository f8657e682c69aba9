from setuptools import setup

package_name = 'fara_description'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    # The URDF and the drive-train file live inside the Python package so that the core finds
    # them with importlib.resources in any install; they are also installed to share/ as ROS
    # tools (robot_state_publisher, RViz) expect.
    package_data={package_name: ['urdf/*.urdf', 'config/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/urdf', ['fara_description/urdf/fara_at2.urdf']),
        ('share/' + package_name + '/config', ['fara_description/config/drive_train.yaml']),
    ],
    install_requires=['setuptools', 'pyyaml'],
    zip_safe=True,
    maintainer='FTC maintainers',
    maintainer_email='eng@example.com',
    description='URDF and drive-train parameters of the 3-DOF FARA-AT2 arm.',
    license='Apache-2.0',
)
