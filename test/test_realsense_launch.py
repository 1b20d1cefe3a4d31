"""corrector.launch's RealSense block (launch arg realsense), loaded by roslaunch against a
stand-in realsense2_camera package: realsense2_camera is not in Debian, so the test writes a
package of that name whose rs_camera.launch declares the args corrector.launch passes (the
real rs_camera.launch has them all) and records their values as parameters."""

import json
import math
import os
import subprocess

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
LAUNCH = os.path.join(os.path.dirname(HERE), 'launch', 'corrector.launch')
SYSTEM_PY = '/usr/bin/python3'

PASSED_ARGS = {'serial_no': '""', 'color_width': '-1', 'color_height': '-1', 'color_fps': '-1',
               'enable_depth': 'true'}

# One interpreter loads every configuration (rospkg's crawl of the package path is cached).
CONFIGS = {
    'default': [],
    'realsense': ['realsense:=true', 'rs_serial_no:=012345'],
    'from_link': ['realsense:=true', 'aruco_from_driver:=false'],
    'mount': ['realsense:=true', 'rs_x:=0.2', 'rs_z:=0.35', 'rs_pitch:=0.1'],
}
LOAD = r'''
import json, sys
import roslaunch.config
out = {}
for key, args in json.loads(sys.argv[2]).items():
    cfg = roslaunch.config.load_config_default([(sys.argv[1], ['rviz:=false'] + args)], None,
                                               verbose=False)
    out[key] = {
        'nodes': [[n.name, n.package, n.type, n.args] for n in cfg.nodes],
        'params': dict((k, v.value) for k, v in cfg.params.items() if k.startswith('/fake_rs/')),
    }
print(json.dumps(out))
'''


@pytest.fixture(scope='module')
def configs(tmp_path_factory):
    if not os.path.exists(SYSTEM_PY):
        pytest.skip('no %s' % SYSTEM_PY)
    if subprocess.call([SYSTEM_PY, '-c', 'import roslaunch, rospkg'],
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) != 0:
        pytest.skip('roslaunch is not importable')
    probe = subprocess.run([SYSTEM_PY, '-c', 'import rospkg; print(rospkg.RosPack().get_path('
                            '"ar_markers_correction"))'], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, universal_newlines=True)
    if probe.returncode != 0:
        pytest.skip('ar_markers_correction is not on ROS_PACKAGE_PATH (source build_ws/devel)')
    fake = tmp_path_factory.mktemp('fake_ros')
    pkg = fake / 'realsense2_camera'
    (pkg / 'launch').mkdir(parents=True)
    (pkg / 'package.xml').write_text(
        '<?xml version="1.0"?>\n<package format="3"><name>realsense2_camera</name>'
        '<version>0.0.0</version><description>stand-in for the tests</description>'
        '<maintainer email="dev@example.com">test</maintainer><license>BSD</license>'
        '<buildtool_depend>catkin</buildtool_depend></package>\n')
    (pkg / 'launch' / 'rs_camera.launch').write_text(
        '<launch>\n' + ''.join('  <arg name="%s" default=%s/>\n'
                               % (k, v if v.startswith('"') else '"%s"' % v)
                               for k, v in PASSED_ARGS.items())
        + ''.join('  <param name="fake_rs/%s" type="str" value="$(arg %s)"/>\n' % (k, k)
                  for k in PASSED_ARGS) + '</launch>\n')
    env = dict(os.environ)
    env['ROS_PACKAGE_PATH'] = str(fake) + os.pathsep + env.get('ROS_PACKAGE_PATH', '')
    env['ROS_HOME'] = str(fake / 'ros_home')
    p = subprocess.run([SYSTEM_PY, '-c', LOAD, LAUNCH, json.dumps(CONFIGS)], env=env,
                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    loaded = json.loads(p.stdout.strip().splitlines()[-1])
    for out in loaded.values():
        out['tf'] = dict((n[0], n[3].split()) for n in out['nodes']
                         if n[2] == 'static_transform_publisher')
    return loaded


def _matrix(args):
    """4x4 of static_transform_publisher's 'x y z yaw pitch roll parent child'."""
    x, y, z, yaw, pitch, roll = (float(v) for v in args[:6])
    cy, sy, cp, sp, cr, sr = (math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch),
                              math.cos(roll), math.sin(roll))
    T = np.eye(4)
    T[:3, :3] = np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                          [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                          [-sp, cp * sr, cp * cr]])
    T[:3, 3] = [x, y, z]
    return T


def test_default_has_no_realsense(configs):
    out = configs['default']
    assert out['params'] == {}
    assert 'camera_mount_tf' in out['tf'] and 'camera_link_tf' not in out['tf']
    assert out['tf']['camera_mount_tf'][-2:] == ['base_link', 'camera_aruco']


def test_realsense_starts_the_driver_at_1280x720_30fps_without_depth(configs):
    out = configs['realsense']
    assert out['params'] == {'/fake_rs/serial_no': '012345', '/fake_rs/color_width': '1280',
                             '/fake_rs/color_height': '720', '/fake_rs/color_fps': '30',
                             '/fake_rs/enable_depth': 'false'}
    tf = out['tf']
    assert 'camera_mount_tf' not in tf           # camera_aruco keeps a single parent
    assert tf['camera_link_tf'][-2:] == ['base_link', 'camera_link']
    assert tf['camera_aruco_tf'] == ['0', '0', '0', '0', '0', '0', 'camera_color_optical_frame',
                                     'camera_aruco']


def test_camera_link_mount_and_nominal_optical_frame_agree_with_camera_mount(configs):
    rs = configs['from_link']['tf']
    assert rs['camera_aruco_tf'][-2:] == ['camera_link', 'camera_aruco']
    chain = _matrix(rs['camera_link_tf']) @ _matrix(rs['camera_aruco_tf'])
    direct = _matrix(configs['default']['tf']['camera_mount_tf'])
    # the same optical rotation (x right, y down, z forward) as the direct camera_mount ...
    np.testing.assert_allclose(chain[:3, :3], direct[:3, :3], atol=1e-12)
    np.testing.assert_allclose(chain[:3, :3] @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    # ... 15 mm to the left of camera_link (the colour imager of a D435i)
    np.testing.assert_allclose(chain[:3, 3] - direct[:3, 3], [0, 0.015, 0], atol=1e-12)


def test_mount_args_reach_the_transform(configs):
    tf = configs['mount']['tf']
    assert tf['camera_link_tf'][:6] == ['0.2', '0.0', '0.35', '0.0', '0.1', '0.0']
