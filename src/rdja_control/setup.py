from glob import glob

from setuptools import find_packages, setup

package_name = 'rdja_control'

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
        'The RDJ-DA and arm models as a ROS-free library; the spring-deflection estimator, '
        'impedance controller and 1m2b and 4m arm controller nodes; the design, arm-analysis and '
        'measurement, validation and stack tools.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'spring_deflection_estimator = rdja_control.nodes.estimator:main',
            'impedance_controller = rdja_control.nodes.impedance_controller:main',
            'arm_1m2b_controller = rdja_control.nodes.arm_controller:main',
            'arm_4m_controller = rdja_control.nodes.arm_controller:main_4m',
            'composed_stack = rdja_control.composed.container:main',
            'stack = rdja_control.tools.stack:main',
            'rdja-stack = rdja_control.tools.stack:main',
            'rdja-design = rdja_control.tools.design_cli:main',
            'rdja-arm = rdja_control.tools.arm_cli:main',
            'rdja-validate = rdja_control.tools.validate_cli:main',
            'rdja-bag = rdja_control.tools.bag_cli:main',
            'rdja-calibrate = rdja_control.tools.calibrate:main',
        ],
    },
)
