from glob import glob

from setuptools import find_packages, setup

package_name = 'mocap_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    # c3d and rosbags are pip-only (no rosdep keys): see package.xml and the README (mocap_bridge).
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Mecanum developers',
    maintainer_email='dev@mecanum.local',
    description='A.R.T. DTrack2 motion capture into ROS 2: parser, sources, node, sender, bag converter',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'mocap_node = mocap_bridge.node:main',
            'mocap_to_bag = mocap_bridge.to_bag:main',
            'dtrack_sender = mocap_bridge.sender:main',
        ],
    },
)
