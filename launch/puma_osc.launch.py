"""ros2 launch puma_osc puma_osc.launch.py [clock_mode:=realtime|lockstep] [controller:=...] ...

Starts the three nodes of the control graph with the package's YAML files (share/puma_osc/
config), as `bringup` does, for use on a ROS 2 Jazzy install:

    sim        PyBullet PUMA 560 (joints 1, 4, 6 braked for the planar experiment)
    parameter  Lambda, Pi, p at 50 Hz
    servo      the sliding law (or a PD baseline) at 100 Hz

Arguments: clock_mode (realtime | lockstep; sets the sim's mode and both controllers' clock_mode),
controller (sliding | sliding_sgn | pd | velocity_pd), coords (planar | spatial), held_joints
(1-based, '[1,4,6]' for planar), start_on_goal (lockstep: the servo answers no tick before the
first goal), respawn (true: a node that dies is started again after RESPAWN_DELAY_S; the
graph takes it back at once, docs/clock-and-safety.md). Launch substitutions are read as
YAML, so '[1,4,6]' becomes a list of integers and 'true' a bool. The nodes keep the wall
clock (no use_sim_time): their lockstep waits are
wall-clock timeouts, and their ticks follow the stamps of the joint states. Goals then come
from `ros2 run puma_osc goal ...` and a recording from `ros2 bag record -a -s mcap` or
`ros2 run puma_osc record`.

Not run here (`ros2 launch` is not installable on the development machines);
test/test_launch.py checks the file's executables and configuration files against the
package. `bringup` is the tested way to run the whole experiment.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'puma_osc'
RESPAWN_DELAY_S = 1.0  # [s] before a node that died is started again


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    mode = LaunchConfiguration('clock_mode')
    coords = LaunchConfiguration('coords')
    args = [
        DeclareLaunchArgument('clock_mode', default_value='realtime',
                              choices=['realtime', 'lockstep'],
                              description='clock mode of the sim and both controller levels'),
        DeclareLaunchArgument('controller', default_value='sliding',
                              choices=['sliding', 'sliding_sgn', 'pd', 'velocity_pd'],
                              description='servo law'),
        DeclareLaunchArgument('coords', default_value='planar', choices=['planar', 'spatial'],
                              description='operational coordinates'),
        DeclareLaunchArgument('held_joints', default_value='[1,4,6]',
                              description='joints the brakes hold, 1-based ([] for spatial)'),
        DeclareLaunchArgument('start_on_goal', default_value='false',
                              description='lockstep: no servo tick before the first goal'),
        DeclareLaunchArgument('respawn', default_value='true', choices=['true', 'false'],
                              description='start a node again when it dies'),
    ]
    # launch (Jazzy) takes respawn as a substitution of type bool, respawn_delay as a float only
    respawn = {'respawn': LaunchConfiguration('respawn'), 'respawn_delay': RESPAWN_DELAY_S}
    sim = Node(
        package=PACKAGE, executable='sim', name='sim', output='screen', **respawn,
        parameters=[os.path.join(config, 'sim.yaml'),
                    {'clock_mode': mode, 'held_joints': LaunchConfiguration('held_joints')}])
    parameter = Node(
        package=PACKAGE, executable='parameter', name='parameter', output='screen', **respawn,
        parameters=[os.path.join(config, 'parameter.yaml'),
                    {'clock_mode': mode, 'coords': coords}])
    servo = Node(
        package=PACKAGE, executable='servo', name='servo', output='screen', **respawn,
        parameters=[os.path.join(config, 'servo.yaml'), {
            'clock_mode': mode, 'coords': coords,
            'controller': LaunchConfiguration('controller'),
            'lockstep_start_on_goal': LaunchConfiguration('start_on_goal'),
        }])
    return LaunchDescription(args + [sim, parameter, servo])
