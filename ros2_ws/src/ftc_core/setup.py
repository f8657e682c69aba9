from glob import glob

from setuptools import find_packages, setup

package_name = 'ftc_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # The presets live inside the Python package, where the core loads them from in any
    # install; they are also installed to share/ so that ROS tools find them with ament_index.
    package_data={package_name: ['presets/*.yaml', 'scenarios/*.yaml', 'campaigns/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ] + [(f'share/{package_name}/{folder}', sorted(glob(f'{package_name}/{folder}/*.yaml')))
         for folder in ('presets', 'scenarios', 'campaigns')],
    install_requires=['setuptools', 'numpy', 'pyyaml', 'tqdm'],
    zip_safe=True,
    maintainer='FTC maintainers',
    maintainer_email='eng@example.com',
    description='rclpy-free core of the FARA-AT2 fault-tolerant control graph.',
    license='Apache-2.0',
)
