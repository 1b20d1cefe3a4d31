"""The launch files that start a detector, loaded by roslaunch (no roscore, no node started):
which nodes each configuration generates and the parameters and remappings they get.

aruco_ros is not in Debian: roslaunch loads a ``<node pkg="aruco_ros">`` without looking the
package up (it resolves a package when it starts the node), so the aruco_ros configurations
load here without it; ``test/test_realsense_launch.py`` covers the RealSense include."""

import json
import os
import subprocess

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
LAUNCH = os.path.join(os.path.dirname(HERE), 'launch')
SYSTEM_PY = '/usr/bin/python3'

# (launch file, args) per configuration; one interpreter loads them all.
CONFIGS = {
    'sim_images': ('simulation.launch', ['mode:=images']),
    'sim_images_aruco_ros': ('simulation.launch', ['mode:=images', 'detector:=aruco_ros',
                                                   'marker_size:=0.135']),
    'sim_detections': ('simulation.launch', ['seed:=4', 'noise_seed:=9']),
    'sim_new_names': ('simulation.launch', ['sim_seed:=5', 'end_action:=shutdown']),
    'corrector_opencv': ('corrector.launch', ['detector:=opencv', 'marker_size:=0.135',
                                              'dictionary:=DICT_4X4_50', 'image:=/cam/image',
                                              'camera_info:=/cam/info', 'seed:=3',
                                              'correction:=false']),
    'corrector_aruco_ros': ('corrector.launch', ['detector:=aruco_ros', 'image:=/cam/image',
                                                 'camera_info:=/cam/info',
                                                 'camera_frame:=cam_optical',
                                                 'noise_seed:=8']),
    'ekf_params': ('corrector.launch', ['ekf_params:=$(find ar_markers_correction)/config/'
                                        'ekf_sim.yaml']),
    'ekf_extra_params': ('turtlebotEKF.launch', ['extra_params:=$(find ar_markers_correction)/'
                                                 'config/ekf_sim.yaml']),
}
LOAD = r'''
import json, os, sys
import roslaunch.config
out = {}
for key, (name, args) in json.loads(sys.argv[2]).items():
    cfg = roslaunch.config.load_config_default([(os.path.join(sys.argv[1], name),
                                                 ['rviz:=false'] + args)], None, verbose=False)
    out[key] = {
        'nodes': dict((n.namespace + n.name, {'pkg': n.package, 'type': n.type,
                                              'required': n.required,
                                              'remap': dict(n.remap_args)})
                      for n in cfg.nodes),
        'params': dict((k, v.value) for k, v in cfg.params.items()),
    }
print(json.dumps(out))
'''


@pytest.fixture(scope='module')
def configs(tmp_path_factory):
    if not os.path.exists(SYSTEM_PY):
        pytest.skip('no %s' % SYSTEM_PY)
    probe = subprocess.run([SYSTEM_PY, '-c', 'import roslaunch, rospkg; print(rospkg.RosPack()'
                            '.get_path("ar_markers_correction"))'], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, universal_newlines=True)
    if probe.returncode != 0:
        pytest.skip('roslaunch or ar_markers_correction not found (source build_ws/devel)')
    env = dict(os.environ)
    env['ROS_HOME'] = str(tmp_path_factory.mktemp('ros_home'))
    p = subprocess.run([SYSTEM_PY, '-c', LOAD, LAUNCH, json.dumps(CONFIGS)], env=env,
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def _detector_nodes(out):
    return sorted(k for k, n in out['nodes'].items()
                  if n['type'] in ('aruco_detector.py', 'marker_publisher', 'aruco_ros_adapter.py'))


def test_simulation_images_runs_the_opencv_detector_by_default(configs):
    out = configs['sim_images']
    assert _detector_nodes(out) == ['/ar_detector']
    assert out['params']['/ar_detector/marker_size'] == 0.15
    assert out['params']['/ar_detector/dictionary'] == 'DICT_ARUCO_ORIGINAL'


def test_simulation_images_with_aruco_ros_runs_marker_publisher_and_the_adapter(configs):
    out = configs['sim_images_aruco_ros']
    assert _detector_nodes(out) == ['/aruco_marker_publisher', '/aruco_ros_adapter']
    pub = out['nodes']['/aruco_marker_publisher']
    assert (pub['pkg'], pub['type']) == ('aruco_ros', 'marker_publisher')
    assert pub['remap'] == {'/image': '/camera/color/image_raw',
                            '/camera_info': '/camera/color/camera_info'}
    p = out['params']
    assert p['/aruco_marker_publisher/marker_size'] == 0.135
    assert p['/aruco_marker_publisher/camera_frame'] == 'camera_color_optical_frame'
    assert p['/aruco_marker_publisher/reference_frame'] == ''
    assert p['/aruco_ros_adapter/marker_size'] == 0.135
    adapter = out['nodes']['/aruco_ros_adapter']['remap']
    assert adapter == {'aruco_markers': '/aruco_marker_publisher/markers'}


def test_simulation_detections_mode_has_no_detector(configs):
    assert _detector_nodes(configs['sim_detections']) == []


def test_corrector_launch_passes_the_detector_args(configs):
    out = configs['corrector_opencv']
    assert _detector_nodes(out) == ['/ar_detector']
    p = out['params']
    assert p['/ar_detector/marker_size'] == 0.135
    assert p['/ar_detector/dictionary'] == 'DICT_4X4_50'
    assert out['nodes']['/ar_detector']['remap'] == {'image': '/cam/image',
                                                     'camera_info': '/cam/info'}
    out = configs['corrector_aruco_ros']
    assert _detector_nodes(out) == ['/aruco_marker_publisher', '/aruco_ros_adapter']
    assert out['nodes']['/aruco_marker_publisher']['remap'] == {'/image': '/cam/image',
                                                                '/camera_info': '/cam/info'}
    assert out['params']['/aruco_marker_publisher/camera_frame'] == 'cam_optical'


def test_the_simulator_is_required_for_both_end_actions(configs):
    for key in ('sim_detections', 'sim_new_names'):
        assert configs[key]['nodes']['/simulator']['required'] is True, key
    assert configs['sim_new_names']['params']['/simulator/end_action'] == 'shutdown'


def test_seeds_new_names_and_deprecated_aliases(configs):
    # simulation.launch: sim_seed (the simulation), noise_seed (odomNoise); seed = sim_seed
    assert configs['sim_new_names']['params']['/simulator/seed'] == 5
    p = configs['sim_detections']['params']
    assert (p['/simulator/seed'], p['/odomNoise/seed']) == (4, 9)
    # corrector.launch: noise_seed (odomNoise); seed = noise_seed
    assert configs['corrector_opencv']['params']['/odomNoise/seed'] == 3
    assert configs['corrector_aruco_ros']['params']['/odomNoise/seed'] == 8


def test_correction_arg_sets_the_correction_parameter(configs):
    p = configs['corrector_opencv']['params']
    assert p['/ar_marker_corrector/correction'] is False
    assert '/ar_marker_corrector/correction_enabled' not in p
    assert configs['sim_images']['params']['/ar_marker_corrector/correction'] is False


def test_ekf_params_and_its_deprecated_alias_extra_params(configs):
    for key in ('ekf_params', 'ekf_extra_params'):
        assert configs[key]['params']['/turtlebotEKF/measurement_sigma_floor'] == 0.005, key
    assert configs['corrector_opencv']['params']['/turtlebotEKF/measurement_sigma_floor'] == 0.02
