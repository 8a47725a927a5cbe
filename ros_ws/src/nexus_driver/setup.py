from glob import glob

from setuptools import find_packages, setup

package_name = 'nexus_driver'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/protocol', glob('protocol/*.txt')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Mecanum developers',
    maintainer_email='dev@mecanum.local',
    description='Nexus 10011 serial protocol, firmware and driver node',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'driver_node = nexus_driver.node:main',
            'nexus_bringup = nexus_driver.signcheck:main',
        ],
    },
)
