import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'pend_control'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        (os.path.join('share', PACKAGE, 'launch'), glob(os.path.join('launch', '*.launch.py'))),
        (os.path.join('share', PACKAGE, 'config'), glob(os.path.join('config', '*'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pend maintainers',
    maintainer_email='maintainers@pend.invalid',
    description='Cascade PI-DF, LQR and sliding-mode controllers for the cart-pole, as tunable ROS 2 nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'cascade_pidf = pend_control.cascade_node:main',
            'lqr = pend_control.lqr_node:main',
            'smc = pend_control.smc_node:main',
            'pend-tune = pend_control.cli:main',
            'arm_pid = pend_control.arm_nodes:main_pid',
            'arm_state_feedback = pend_control.arm_nodes:main_state_feedback',
        ],
    },
)
