from glob import glob

from setuptools import setup

package_name = 'sdfc_driver'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml'] + glob('README.md')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='sdfc developers',
    maintainer_email='sdfc@example.org',
    description='Per-joint driver nodes: FPGA firmware emulation at 1 ms (Hall decoding, adaptive LPFs, low-gain loops, SDFC) or SPI bridge',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'driver_node = sdfc_driver.driver_node:main',
        ],
    },
)
