from glob import glob

from setuptools import find_packages, setup

package_name = 'viscover_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'benchmarks', 'viscover_interfaces']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # the default params file, the RViz config and the Foxglove layout: a scene given by
        # name and the default params work from any folder after install
        ('share/' + package_name + '/config',
         sorted(glob('config/*.yaml') + glob('config/*.rviz') + glob('config/*.json'))),
        ('share/' + package_name + '/config/experiments', glob('config/experiments/*.yaml')),
        ('share/' + package_name + '/maps/piazza', glob('maps/piazza/*')),
        # `ros2 launch viscover_ros viscover.launch.py` finds it here
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    package_data={package_name: ['view/assets/*', 'view/vendor/three/*']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='viscover developers',
    maintainer_email='viscover@example.org',
    description='Visual coverage of large 3D scenes by a team of camera-carrying ground robots.',
    license='BSD-3-Clause',
    entry_points={
        'console_scripts': [
            'viscover = viscover_ros.cli:main',
            'coverage_controller = viscover_ros.ros.nodes.coverage_controller:main',
            'camera_sim = viscover_ros.ros.nodes.camera_sim:main',
            'diffdrive_sim = viscover_ros.ros.nodes.diffdrive_sim:main',
            'explorer = viscover_ros.ros.nodes.explorer:main',
            'recorder = viscover_ros.ros.nodes.recorder:main',
            'observation_adapter = viscover_ros.ros.nodes.observation_adapter:main',
            'foxglove_bridge = viscover_ros.ros.nodes.foxglove_bridge:main',
            'lifecycle_manager = viscover_ros.ros.nodes.lifecycle_manager:main',
            'radio_sim = viscover_ros.ros.nodes.radio_sim:main',
        ],
    },
)
