
from setuptools import find_packages, setup

package_name = 'rdja_msgs_py'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='rdja maintainers',
    maintainer_email='maintainers@rdja-robotics.org',
    description=(
        'The rdja topic contract in code: topic and joint names, QoS profiles, message/array '
        'conversions and the rosbags typestore.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
