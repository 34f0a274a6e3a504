from glob import glob

from setuptools import setup

package_name = 'sdfc_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name, package_name + '.tools'],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml'] + glob('README.md')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='sdfc developers',
    maintainer_email='sdfc@example.org',
    description='Robot controller: trajectory generator, kinematics (M_k/G_k at 50 Hz), joint states, robot_description, model current feedforward, tools',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'trajectory_node = sdfc_controller.trajectory_node:main',
            'kinematics_node = sdfc_controller.kinematics_node:main',
            'joint_state_node = sdfc_controller.joint_state_node:main',
            'model_feedforward_node = sdfc_controller.model_feedforward_node:main',
            'robot_state_node = sdfc_controller.robot_state_node:main',
            'node_container = sdfc_controller.node_container:main',
            'bag_recorder = sdfc_controller.tools.recorder_node:main',
            'bag_player = sdfc_controller.tools.player_node:main',
            'sdfc = sdfc.cli:main',  # the front door: ros2 run sdfc_controller sdfc tune / experiment ...
        ],
    },
)
