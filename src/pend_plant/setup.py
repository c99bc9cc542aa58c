import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'pend_plant'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'), glob(os.path.join('config', '*.yaml'))),
        (os.path.join('share', PACKAGE, 'models'), glob(os.path.join('models', '*'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pend maintainers',
    maintainer_email='maintainers@pend.invalid',
    description='Cart-and-pole physics: nonlinear model, composable physical effects, simulator node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_sim = pend_plant.sim_node:main',
            'pend-plant = pend_plant.cli:main'
        ],
    },
)
