import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'pend_id'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'), glob(os.path.join('config', '*.yaml'))),
        (os.path.join('share', PACKAGE, 'launch'), glob(os.path.join('launch', '*.launch.py'))),
        # the real runs of the thesis plant, with their README and provenance (the repository's
        # data/ is a link to this package's data/)
        (os.path.join('share', PACKAGE, 'data', 'tcc_identification'),
         glob(os.path.join('data', 'tcc_identification', '*'))),
        # generated helicopter-arm runs for the docs' arm commands (PROVENANCE.md: how, the truth)
        (os.path.join('share', PACKAGE, 'data', 'arm_labsim_example'),
         glob(os.path.join('data', 'arm_labsim_example', '*'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pend maintainers',
    maintainer_email='maintainers@pend.invalid',
    description='Identification of the cart-pole: excitation, rosbag2 recording, ARX/ARMAX, model-against-measurement diagnosis.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'pend-id = pend_id.cli:main',
            'pend-demo = pend_id.demo:main',
            'pend-graph = pend_id.graph:main',
            'identifier = pend_id.nodes.identifier_node:main',
            'recorder = pend_id.nodes.recorder_node:main',
            'replay = pend_id.nodes.replay_node:main',
        ],
    },
)
