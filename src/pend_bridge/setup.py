from setuptools import find_packages, setup

PACKAGE = 'pend_bridge'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pend maintainers',
    maintainer_email='maintainers@pend.invalid',
    description='Serial bridge between ROS 2 and the Arduino Due firmware of the real plant.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'serial_bridge = pend_bridge.bridge_node:main',
            'firmware_emulator = pend_bridge.emulator:main',
        ],
    },
)
