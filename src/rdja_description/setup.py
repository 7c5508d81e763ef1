from glob import glob

from setuptools import find_packages, setup

package_name = 'rdja_description'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['config/*', 'urdf/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob(package_name + '/config/*')),
        ('share/' + package_name + '/urdf', glob(package_name + '/urdf/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='rdja maintainers',
    maintainer_email='maintainers@rdja-robotics.org',
    description=(
        'URDF models of the RDJ-DA joint bench and the two-link 1m2b arm, the nagai2011 and '
        'salvucci2013 parameter sets, and their loaders (Pinocchio).'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
