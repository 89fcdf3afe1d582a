from glob import glob

from setuptools import find_packages, setup

package_name = 'head_kinematics'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
        # The parameter files live once, in the repository's config/ folder.
        ('share/' + package_name + '/config', [
            '../../config/robot.yaml', '../../config/robot.urdf',
            '../../config/head_state_publisher.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Active Vision Head maintainers',
    maintainer_email='maintainers@active-vision-head.org',
    description='Kinematics of the active-vision head and the head_state_publisher node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'head_state_publisher = head_kinematics.head_state_publisher_node:main',
        ],
    },
)
