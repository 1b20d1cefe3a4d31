"""launch/robot.launch (the real TurtleBot, and sim:=true) and what it changes in
corrector.launch, loaded by roslaunch (no node is started): the nodes, their parameters and
remappings, the static transforms."""
import json
import os
import subprocess

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
LAUNCH = os.path.join(os.path.dirname(HERE), 'launch')
SYSTEM_PY = '/usr/bin/python3'
CONFIGS = {
    'robot': ['robot.launch'],
    'robot_loc': ['robot.launch', 'mode:=localization', 'map_file:=/tmp/lab.yaml',
                  'transform_tolerance:=0.25', 'cam_parent:=camera_plate', 'detector:=none',
                  'frame_update:=joint', 'pose_on_frame:=true'],
    'sim': ['robot.launch', 'sim:=true'],
    'demo': ['corrector.launch'],
}
LOAD = r'''
import json, os, sys
import roslaunch.config
out = {}
for key, args in json.loads(sys.argv[2]).items():
    cfg = roslaunch.config.load_config_default(
        [(os.path.join(sys.argv[1], args[0]), ['rviz:=false'] + args[1:])], None, verbose=False)
    out[key] = {
        'nodes': dict((n.name, {'type': n.type, 'args': n.args,
                                'remap': dict(n.remap_args)}) for n in cfg.nodes),
        'params': dict((k, v.value) for k, v in cfg.params.items()),
    }
print(json.dumps(out))
'''


@pytest.fixture(scope='module')
def configs(tmp_path_factory):
    if not os.path.exists(SYSTEM_PY) or subprocess.call(
            [SYSTEM_PY, '-c', 'import rospkg; rospkg.RosPack().get_path("ar_markers_correction")'],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) != 0:
        pytest.skip('roslaunch or the package is not available (source build_ws/devel)')
    env = dict(os.environ, ROS_HOME=str(tmp_path_factory.mktemp('ros_home')))
    p = subprocess.run([SYSTEM_PY, '-c', LOAD, LAUNCH, json.dumps(CONFIGS)], env=env,
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def ekf(cfg, key):
    return cfg['params']['/turtlebotEKF/' + key]


def test_robot_mode_is_the_rep105_chain_on_the_robots_odometry(configs):
    cfg = configs['robot']
    names = set(cfg['nodes'])
    assert 'odomNoise' not in names and 'simulator' not in names
    assert not names & {'map_to_odom_tf', 'map_to_odom_noise_tf'}   # no static map -> odom
    assert cfg['nodes']['turtlebotEKF']['remap']['odom'] == '/odom'
    assert ekf(cfg, 'publish_tf') is True and ekf(cfg, 'odom_frame') == 'odom'
    assert ekf(cfg, 'base_frame') == 'base_footprint'
    assert ekf(cfg, 'transform_tolerance') == 0.1 and ekf(cfg, 'mode') == 'slam'
    assert ekf(cfg, 'measurement_sigma_floor') == 0.02          # config/ekf.yaml, not the sim's
    assert cfg['params']['/ar_marker_corrector/target_frame'] == 'base_footprint'
    assert cfg['params']['/use_sim_time'] is False
    assert cfg['nodes']['camera_mount_tf']['args'].split()[-2:] == ['base_link', 'camera_aruco']
    assert cfg['nodes']['ar_detector']['type'] == 'aruco_detector.py'


def test_robot_mode_arguments_reach_the_nodes(configs):
    cfg = configs['robot_loc']
    assert ekf(cfg, 'mode') == 'localization' and ekf(cfg, 'map_file') == '/tmp/lab.yaml'
    assert ekf(cfg, 'frame_update') == 'joint'
    assert ekf(configs['robot'], 'frame_update') == 'sequential'     # config/ekf.yaml's
    assert ekf(cfg, 'pose_on_frame') is True
    assert ekf(configs['robot'], 'pose_on_frame') is False          # config/ekf.yaml's
    assert ekf(cfg, 'transform_tolerance') == 0.25
    mount = cfg['nodes']['camera_mount_tf']['args'].split()
    assert mount[-2:] == ['camera_plate', 'camera_aruco']
    assert 'ar_detector' not in cfg['nodes']


def test_sim_robot_mode_runs_the_simulator_in_simulated_time(configs):
    cfg = configs['sim']
    assert cfg['nodes']['simulator']['type'] == 'simulator_node.py'
    assert cfg['params']['/use_sim_time'] is True
    assert ekf(cfg, 'base_frame') == 'base_link' and ekf(cfg, 'publish_tf') is True
    assert cfg['params']['/simulator/base_frame'] == 'base_link'
    assert cfg['params']['/simulator/odom_frame'] == 'odom'
    assert ekf(cfg, 'measurement_sigma_floor') == 0.005          # config/ekf_sim.yaml
    assert 'ar_detector' not in cfg['nodes'] and 'odomNoise' not in cfg['nodes']


def test_the_demo_launch_keeps_its_behaviour(configs):
    cfg = configs['demo']
    assert {'odomNoise', 'map_to_odom_tf', 'map_to_odom_noise_tf'} <= set(cfg['nodes'])
    assert cfg['nodes']['turtlebotEKF']['remap']['odom'] == '/odomNoise'
    assert ekf(cfg, 'publish_tf') is False and ekf(cfg, 'odom_frame') == 'odom_noise'
    assert ekf(cfg, 'base_frame') == 'base_link' and ekf(cfg, 'mode') == 'slam'
    assert cfg['params']['/ar_marker_corrector/target_frame'] == 'base_link'
    assert cfg['nodes']['camera_mount_tf']['args'].split()[-2:] == ['base_link', 'camera_aruco']
