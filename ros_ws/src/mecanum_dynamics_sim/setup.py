from glob import glob

from setuptools import find_packages, setup

package_name = 'mecanum_dynamics_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Mecanum developers',
    maintainer_email='dev@mecanum.local',
    description='Mecanum vehicle dynamics (suggested, approximation, wheelchair), motors and simulator node',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'mecanum_sim = mecanum_dynamics_sim.cli:main',
            'sim_node = mecanum_dynamics_sim.node:main',
        ],
    },
)
