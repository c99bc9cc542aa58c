import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'pend_console'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['static/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'), glob(os.path.join('config', '*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='pend maintainers',
    maintainer_email='maintainers@pend.invalid',
    description='Operator console for the cart-pole: a web page served by a ROS 2 node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'console = pend_console.console_node:main',
        ],
    },
)
