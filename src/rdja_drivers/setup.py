from glob import glob

from setuptools import find_packages, setup

package_name = 'rdja_drivers'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['config/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        # Its nodes as components a composed container loads by name (rdja_msgs_py.components).
        ('share/ament_index/resource_index/rdja_components', ['resource/rdja_components/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob(package_name + '/config/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='rdja maintainers',
    maintainer_email='maintainers@rdja-robotics.org',
    description=(
        'The CiA 402 CAN motor driver node over python-can, the simulated drives and plant physics '
        'it can host.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'can_motor_driver = rdja_drivers.driver_node:main',
        ],
    },
)
