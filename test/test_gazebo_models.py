"""Tests of the Gazebo tag models and worlds (ar_markers_correction.sim.gazebo_models, thesis §13.4)
and of their command line (ar_markers_correction.tools.generate_aruco_models): the textures decode
to their ids, the XML parses, the box is the thesis' and each world places every marker of its YAML
at its position, height and facing."""

import glob
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

cv2 = pytest.importorskip('cv2')

from ar_markers_correction.sim import gazebo_models as gm  # noqa: E402
from ar_markers_correction.core.transforms import rpy_matrix  # noqa: E402
from ar_markers_correction.sim.world import load_world  # noqa: E402
from ar_markers_correction.tools.generate_aruco_models import parse_ids  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
WORLDS = sorted(glob.glob(os.path.join(ROOT, 'config', 'worlds', '*.yaml')))
COMMITTED = os.path.join(ROOT, 'config', 'gazebo')


def _detect(image):
    """(ids, corners) of DICT_ARUCO_ORIGINAL markers, on either OpenCV aruco API."""
    aruco = cv2.aruco
    get = getattr(aruco, 'getPredefinedDictionary', None) or aruco.Dictionary_get
    d = get(aruco.DICT_ARUCO_ORIGINAL)
    if hasattr(aruco, 'ArucoDetector'):
        corners, ids, _ = aruco.ArucoDetector(d, aruco.DetectorParameters()).detectMarkers(image)
    else:
        corners, ids, _ = aruco.detectMarkers(image, d,
                                              parameters=aruco.DetectorParameters_create())
    return ([] if ids is None else [int(i) for i in np.ravel(ids)]), corners


def _floats(text):
    return [float(v) for v in text.split()]


@pytest.fixture(scope='module')
def models(tmp_path_factory):
    out = str(tmp_path_factory.mktemp('models'))
    gm.write_models(out, gm.DEFAULT_IDS)
    return out


def test_every_texture_decodes_to_its_id(models):
    for marker_id in gm.DEFAULT_IDS:
        png = os.path.join(models, 'tag_%d' % marker_id, 'materials', 'textures',
                           'aruco_marker_%d.png' % marker_id)
        img = cv2.imread(png, cv2.IMREAD_GRAYSCALE)
        assert img is not None, png
        assert img.shape == (1000, 1000)                 # 900 px marker + 2 x 50 px border
        assert np.all(img[:50] == 255) and np.all(img[:, -50:] == 255)   # the white border
        assert img[60, 60] == 0                          # the black bit border starts at 50
        ids, corners = _detect(img)
        assert ids == [marker_id], png
        c = np.asarray(corners[0]).reshape(4, 2)
        # the marker is upright: its first corner (top-left) is at the image's top-left
        np.testing.assert_allclose(c[0], [50, 50], atol=2.0)
        np.testing.assert_allclose(c[2], [949, 949], atol=2.0)


def test_local_image_helper_matches_the_detector_module():
    local = gm._draw_marker(23, 900, 50)
    assert _detect(local)[0] == [23]
    try:
        from ar_markers_correction.vision.aruco_api import generate_marker_image
    except ImportError:
        pytest.skip('ar_markers_correction.vision.aruco_api not there')
    np.testing.assert_array_equal(local, generate_marker_image('DICT_ARUCO_ORIGINAL', 23, 900, 50))


def test_model_files_parse_and_hold_the_thesis_box(models):
    for marker_id in gm.DEFAULT_IDS:
        d = os.path.join(models, 'tag_%d' % marker_id)
        config = ET.parse(os.path.join(d, 'model.config')).getroot()
        assert config.tag == 'model'
        assert config.find('sdf').text == 'model.sdf'
        assert str(marker_id) in config.find('name').text
        sdf = ET.parse(os.path.join(d, 'model.sdf')).getroot()
        model = sdf.find('model')
        assert model.get('name') == 'tag_%d' % marker_id
        assert model.find('static').text == 'true'
        for kind in ('visual', 'collision'):
            el = model.find('link/%s' % kind)
            assert _floats(el.find('geometry/box/size').text) == [0.15, 0.15, 0.015]
        script = model.find('link/visual/material/script')
        assert script.find('name').text == 'aruco_tag_%d' % marker_id
        uris = [u.text for u in script.findall('uri')]
        assert 'model://tag_%d/materials/textures' % marker_id in uris
        with open(os.path.join(d, 'materials', 'scripts', 'tag.material')) as f:
            material = f.read()
        assert 'material aruco_tag_%d' % marker_id in material
        assert 'texture aruco_marker_%d.png' % marker_id in material
        assert material.count('{') == material.count('}')


def _visual_pose(models, marker_id):
    sdf = ET.parse(os.path.join(models, 'tag_%d' % marker_id, 'model.sdf')).getroot()
    p = _floats(sdf.find('model/link/visual/pose').text)
    return np.array(p[:3]), rpy_matrix(*p[3:])


def test_printed_face_looks_along_model_x_upright_at_the_origin(models):
    t, R = _visual_pose(models, 20)
    thickness = 0.015
    # Gazebo's box UVs: on the +z face the image top is towards box +x, its right towards -y
    normal, up, right = R @ [0, 0, 1], R @ [1, 0, 0], R @ [0, -1, 0]
    np.testing.assert_allclose(normal, [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(up, [0, 0, 1], atol=1e-9)
    # seen from the front (looking along -x, up +z) the viewer's right is +y: not mirrored
    np.testing.assert_allclose(right, np.cross([-1, 0, 0], [0, 0, 1]), atol=1e-9)
    np.testing.assert_allclose(t + R @ [0, 0, thickness / 2.0], [0, 0, 0], atol=1e-9)


@pytest.mark.parametrize('world_file', WORLDS, ids=os.path.basename)
def test_world_places_the_markers_of_its_yaml(tmp_path, models, world_file):
    world = load_world(world_file)
    path = gm.write_world(world, str(tmp_path / (world.name + '.world')))
    root = ET.parse(path).getroot()
    assert root.tag == 'sdf'
    w = root.find('world')
    assert w.get('name') == world.name
    uris = [i.find('uri').text for i in w.findall('include')]
    assert 'model://ground_plane' in uris and 'model://sun' in uris
    tags = dict((i.find('name').text, i) for i in w.findall('include')
                if i.find('uri').text.startswith('model://tag_'))
    assert sorted(tags) == sorted('tag_%d' % m.id for m in world.markers)
    _, R_vis = _visual_pose(models, 20)
    t_vis, _ = _visual_pose(models, 20)
    for m in world.markers:
        inc = tags['tag_%d' % m.id]
        assert inc.find('uri').text == 'model://tag_%d' % m.id
        pose = _floats(inc.find('pose').text)
        np.testing.assert_allclose(pose[:3], [m.x, m.y, m.z], atol=1e-9)
        assert pose[3] == 0.0 and pose[4] == 0.0
        assert math.cos(pose[5] - m.facing) == pytest.approx(1.0, abs=1e-12)
        # the printed face looks along the marker's facing, its centre at the marker position
        R = rpy_matrix(*pose[3:])
        np.testing.assert_allclose(R @ R_vis @ [0, 0, 1], m.normal, atol=1e-9)
        centre = np.array(pose[:3]) + R @ (t_vis + R_vis @ [0, 0, 0.0075])
        np.testing.assert_allclose(centre, m.position, atol=1e-9)


@pytest.mark.parametrize('world_file', WORLDS, ids=os.path.basename)
def test_committed_world_files_are_up_to_date(world_file):
    world = load_world(world_file)
    committed = os.path.join(COMMITTED, world.name + '.world')
    assert os.path.exists(committed), 'run scripts/generate_aruco_models'
    with open(committed) as f:
        text = f.read()
    assert text == gm.world_sdf(world, os.path.relpath(world_file, ROOT)), (
        '%s is stale: run scripts/generate_aruco_models' % committed)


def test_parse_ids():
    assert parse_ids(['20-29']) == list(range(20, 30))
    assert parse_ids(['16', '18,20-21', '16']) == [16, 18, 20, 21]
    for bad in (['x'], ['29-20'], ['2000'], ['-3']):
        with pytest.raises(ValueError):
            parse_ids(bad)
    assert gm.black_square_side() == pytest.approx(0.135)


def test_cli_adds_the_world_ids(tmp_path):
    out, worlds_out = str(tmp_path / 'models'), str(tmp_path / 'worlds')
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, 'src'))
    p = subprocess.run([sys.executable, os.path.join(ROOT, 'scripts', 'generate_aruco_models'),
                        '--ids', '20', '--out', out, '--worlds-out', worlds_out, '--quiet',
                        '--worlds'] + WORLDS, env=env, stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, universal_newlines=True, timeout=120)
    assert p.returncode == 0, p.stderr
    ids = sorted(set(m.id for w in WORLDS for m in load_world(w).markers) | {20})
    assert sorted(os.listdir(out)) == sorted('tag_%d' % i for i in ids)
    assert sorted(os.listdir(worlds_out)) == sorted(load_world(w).name + '.world' for w in WORLDS)
    assert 'black square 0.1350 m' in p.stdout
