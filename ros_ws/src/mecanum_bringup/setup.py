from setuptools import find_packages, setup

package_name = 'mecanum_bringup'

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
    maintainer='Mecanum developers',
    maintainer_email='dev@mecanum.local',
    description='sim_stack and hardware_stack, rosbag2 record/play with rclpy + rosbags, the scripted '
                'simulator drive demo, odom_eval',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'bag_record = mecanum_bringup.record_node:main',
            'bag_play = mecanum_bringup.play_node:main',
            'drive_demo = mecanum_bringup.demo:main',
            'odom_eval = mecanum_bringup.odom_eval:main',
            'sim_stack = mecanum_bringup.sim_stack:main',
            'hardware_stack = mecanum_bringup.hardware_stack:main',
        ],
    },
)
