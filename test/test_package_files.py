"""The catkin package's files agree with each other (what catkin_lint cannot see)."""
import os
import re
import xml.etree.ElementTree as ET

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def read(path):
    with open(os.path.join(ROOT, path)) as f:
        return f.read()


def test_every_script_is_installed_and_executable():
    cmake = read('CMakeLists.txt')
    block = cmake[cmake.index('catkin_install_python(PROGRAMS'):]
    block = block[:block.index(')')]
    listed = sorted(re.findall(r'scripts/(\S+)', block))
    present = sorted(os.listdir(os.path.join(ROOT, 'scripts')))
    assert listed == present
    for f in present:
        path = os.path.join(ROOT, 'scripts', f)
        assert os.access(path, os.X_OK), '%s is not executable' % f
        with open(path) as fh:
            assert fh.readline().startswith('#!/usr/bin/env python3'), f


def test_every_message_is_generated():
    cmake = read('CMakeLists.txt')
    block = cmake[cmake.index('add_message_files('):]
    block = block[:block.index(')')]
    assert sorted(re.findall(r'(\w+\.msg)', block)) == sorted(os.listdir(os.path.join(ROOT, 'msg')))


def test_every_service_is_generated():
    cmake = read('CMakeLists.txt')
    block = cmake[cmake.index('add_service_files('):]
    block = block[:block.index(')')]
    assert sorted(re.findall(r'(\w+\.srv)', block)) == sorted(os.listdir(os.path.join(ROOT, 'srv')))
    assert cmake.index('add_service_files(') < cmake.index('generate_messages(')


def test_the_public_messages_are_the_thesis_ones():
    """Field names and types of BetterPoints / PointArray are the public interface (SPEC)."""
    def fields(name):
        out = []
        for line in read('msg/%s' % name).splitlines():
            line = line.split('#')[0].strip()
            if line:
                out.append(tuple(line.split()))
        return out
    assert fields('BetterPoints.msg') == [('int32', 'id'),
                                          ('geometry_msgs/PointStamped', 'position'),
                                          ('geometry_msgs/PointStamped', 'deviation')]
    assert fields('PointArray.msg') == [('BetterPoints[]', 'points')]


def test_package_xml_is_format_3_and_names_the_package():
    root = ET.fromstring(read('package.xml'))
    assert root.get('format') == '3'
    assert root.find('name').text == 'ar_markers_correction'
    deps = set(e.text for e in root if e.tag.endswith('depend'))
    for needed in ('rospy', 'tf2_ros', 'nav_msgs', 'visualization_msgs', 'geometry_msgs',
                   'message_runtime', 'python3-numpy', 'python3-yaml', 'rostest'):
        assert needed in deps, needed


def test_rviz_2d_pose_estimate_publishes_the_ekf_initialpose():
    import yaml
    from ar_markers_correction.nodes import params
    cfg = yaml.safe_load(read('rviz/ekf_slam.rviz'))
    tools = dict((t['Class'], t) for t in cfg['Visualization Manager']['Tools'])
    topic = params.EKF_NODE.defaults()['initialpose_topic']
    assert tools['rviz/SetInitialPose']['Topic'] == '/' + topic   # the node at the root
