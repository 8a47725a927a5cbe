from setuptools import find_packages, setup

package_name = 'mecanum_calibration'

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
    description='Identification of the vehicle model (mass properties, friction, motor) from a recorded run',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'mecanum_identify = mecanum_calibration.cli:main',
            'mecanum_excite = mecanum_calibration.excite:main',
        ],
    },
)
