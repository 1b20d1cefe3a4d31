"""Gazebo models of the ArUco tags and worlds of the thesis' environments (thesis §13.4).

ROS-free (numpy, OpenCV for the textures).  For each id the thesis' generator writes::

    <out>/tag_<id>/model.config
    <out>/tag_<id>/model.sdf                       a static 0.15 x 0.15 x 0.015 m box
    <out>/tag_<id>/materials/scripts/tag.material  the Ogre material "aruco_tag_<id>"
    <out>/tag_<id>/materials/textures/aruco_marker_<id>.png
                                                   900 px marker + 50 px white border,
                                                   DICT_ARUCO_ORIGINAL (OpenCV's id 16)

and this module adds a Gazebo world per environment of ``config/worlds/*.yaml``: ground
plane, sun, and every marker of the world included at its position and height, turned by the
yaw of its ``facing`` so that its printed face looks that way.  Use them with::

    export GAZEBO_MODEL_PATH=$PWD/build_ws/gazebo_models:$GAZEBO_MODEL_PATH
    gazebo config/gazebo/gazebo_sim.world

Geometry of a tag model
-----------------------
The box is the thesis' (0.15 x 0.15 face, 0.015 thick along the box's z).  Gazebo textures
every face of a box; on the +z face its UVs (``MeshManager::CreateBox``) put the image's top
edge towards the box's +x and its right edge towards -y, upright and not mirrored as seen
from +z.  The visual's pose turns that face to look along the model's +x with the image's
top up (rotation :data:`FACE_RPY` = roll pi, pitch -pi/2: box z -> model x, box x -> model
z, box y -> model -y) and moves the box back by half its thickness, so the printed face's
centre is the model origin.  In a world a model is included with the pose ``x y z 0 0 yaw``
of the marker (yaw = its facing): the printed face then looks along the facing and its centre
is the marker position of the YAML file, the point the simulator and the EKF use.

The texture covers the whole 0.15 m face, white border included, so the black square that a
detector measures is 0.15 * 900 / 1000 = 0.135 m (:func:`black_square_side`): give the
detector that side for the Gazebo tags, or its ranges come out 11 % too long.

The command line (``scripts/generate_aruco_models``) is
:mod:`ar_markers_correction.tools.generate_aruco_models`.
"""

import math
import os
from xml.sax.saxutils import escape

import numpy as np

__all__ = ['DEFAULT_IDS', 'MARKER_PIXELS', 'BORDER_PIXELS', 'BOX_SIZE', 'DICTIONARY',
           'FACE_RPY', 'black_square_side', 'marker_image', 'model_name', 'model_config',
           'model_sdf', 'material_script', 'write_model', 'write_models', 'world_sdf',
           'write_world']

#: The thesis' ids (its generator loops over 20 .. 29).
DEFAULT_IDS = tuple(range(20, 30))
#: Side of the marker image (black square with its bit border), px.
MARKER_PIXELS = 900
#: White margin around it, px.
BORDER_PIXELS = 50
#: The box, m: the 0.15 x 0.15 face and the 0.015 thickness.
BOX_SIZE = (0.15, 0.15, 0.015)
#: The thesis' dictionary, ``cv2.aruco.Dictionary_get(16)``.
DICTIONARY = 'DICT_ARUCO_ORIGINAL'
#: Roll, pitch, yaw (rad) of the box in the model: its textured +z face looks along +x,
#: the image's top up.
FACE_RPY = (math.pi, -math.pi / 2.0, 0.0)


def black_square_side(face=BOX_SIZE[0], marker_px=MARKER_PIXELS, border_px=BORDER_PIXELS):
    """Side (m) of the black square of a texture of ``marker_px + 2 border_px`` on ``face`` m."""
    return face * marker_px / float(marker_px + 2 * border_px)


# -- the texture ----------------------------------------------------------------

def _draw_marker(marker_id, pixels, border):
    """The marker image on either OpenCV aruco API (4.2 - 4.6 and 4.7+)."""
    import cv2
    aruco = cv2.aruco
    ident = getattr(aruco, DICTIONARY)
    get = getattr(aruco, 'getPredefinedDictionary', None) or getattr(aruco, 'Dictionary_get')
    d = get(ident)
    gen = getattr(aruco, 'generateImageMarker', None) or getattr(aruco, 'drawMarker')
    img = np.asarray(gen(d, int(marker_id), int(pixels)), dtype=np.uint8)
    if border:
        img = cv2.copyMakeBorder(img, border, border, border, border, cv2.BORDER_CONSTANT,
                                 value=255)
    return img


def marker_image(marker_id, marker_px=MARKER_PIXELS, border_px=BORDER_PIXELS):
    """The texture of one tag: uint8 (marker_px + 2 border_px) square, 0 black, 255 white.

    Uses :func:`ar_markers_correction.vision.aruco_api.generate_marker_image` when that
    module is there, else a local equivalent.
    """
    marker_id = int(marker_id)
    if not 0 <= marker_id < 1024:
        raise ValueError('marker id %d: DICT_ARUCO_ORIGINAL has ids 0 .. 1023' % marker_id)
    try:
        from ar_markers_correction.vision.aruco_api import generate_marker_image
    except ImportError:
        return _draw_marker(marker_id, marker_px, border_px)
    return generate_marker_image(DICTIONARY, marker_id, marker_px, border_px)


# -- the model files --------------------------------------------------------------

def model_name(marker_id):
    """``tag_<id>``: the model's directory, its ``model://`` URI and its name."""
    return 'tag_%d' % int(marker_id)


def _num(v):
    """A number for SDF: at most 9 decimals, no trailing zeros."""
    text = ('%.9f' % float(v)).rstrip('0').rstrip('.')
    return '0' if text in ('-0', '') else text


def _pose(xyz, rpy):
    return ' '.join(_num(v) for v in tuple(xyz) + tuple(rpy))


def model_config(marker_id):
    """Text of ``model.config``."""
    return ('<?xml version="1.0"?>\n'
            '<model>\n'
            '  <name>Aruco tag %d</name>\n'
            '  <version>1.0</version>\n'
            '  <sdf version="1.6">model.sdf</sdf>\n'
            '  <author>\n'
            '    <name>ar_markers_correction (after the thesis\' generator)</name>\n'
            '    <email>dev@ar-markers-correction.invalid</email>\n'
            '  </author>\n'
            '  <description>\n'
            '    ArUco tag %d (DICT_ARUCO_ORIGINAL): a static %s x %s x %s m box whose printed\n'
            '    face looks along the model\'s +x, centred on the model origin.\n'
            '  </description>\n'
            '</model>\n' % (int(marker_id), int(marker_id), _num(BOX_SIZE[0]),
                            _num(BOX_SIZE[1]), _num(BOX_SIZE[2])))


def model_sdf(marker_id, size=BOX_SIZE):
    """Text of ``model.sdf``: the static box with the tag's material (module docstring)."""
    name = model_name(marker_id)
    size = tuple(float(v) for v in size)
    pose = _pose((-size[2] / 2.0, 0.0, 0.0), FACE_RPY)
    geometry = ('        <geometry>\n'
                '          <box>\n'
                '            <size>%s</size>\n'
                '          </box>\n'
                '        </geometry>\n' % ' '.join(_num(v) for v in size))
    return ('<?xml version="1.0"?>\n'
            '<sdf version="1.6">\n'
            '  <model name="%s">\n'
            '    <static>true</static>\n'
            '    <link name="link">\n'
            '      <!-- the box\'s textured +z face turned to look along +x (image top up), the\n'
            '           box moved back by half its thickness: the face centre is the origin -->\n'
            '      <visual name="visual">\n'
            '        <pose>%s</pose>\n'
            '%s'
            '        <material>\n'
            '          <script>\n'
            '            <uri>model://%s/materials/scripts</uri>\n'
            '            <uri>model://%s/materials/textures</uri>\n'
            '            <name>aruco_tag_%d</name>\n'
            '          </script>\n'
            '        </material>\n'
            '      </visual>\n'
            '      <collision name="collision">\n'
            '        <pose>%s</pose>\n'
            '%s'
            '      </collision>\n'
            '    </link>\n'
            '  </model>\n'
            '</sdf>\n' % (name, pose, geometry, name, name, int(marker_id), pose, geometry))


def material_script(marker_id):
    """Text of ``materials/scripts/tag.material`` (Ogre material ``aruco_tag_<id>``)."""
    return ('material aruco_tag_%d\n'
            '{\n'
            '  technique\n'
            '  {\n'
            '    pass\n'
            '    {\n'
            '      texture_unit\n'
            '      {\n'
            '        // found through the model\'s materials/textures URI\n'
            '        texture aruco_marker_%d.png\n'
            '        // once per face\n'
            '        scale 1 1\n'
            '      }\n'
            '    }\n'
            '  }\n'
            '}\n' % (int(marker_id), int(marker_id)))


def write_model(out_dir, marker_id, marker_px=MARKER_PIXELS, border_px=BORDER_PIXELS):
    """Write ``<out_dir>/tag_<id>/`` (the four files); return the model directory."""
    import cv2
    marker_id = int(marker_id)
    model_dir = os.path.join(out_dir, model_name(marker_id))
    scripts = os.path.join(model_dir, 'materials', 'scripts')
    textures = os.path.join(model_dir, 'materials', 'textures')
    for d in (scripts, textures):
        if not os.path.isdir(d):
            os.makedirs(d)
    png = os.path.join(textures, 'aruco_marker_%d.png' % marker_id)
    if not cv2.imwrite(png, marker_image(marker_id, marker_px, border_px)):
        raise IOError('%s: OpenCV could not write the texture' % png)
    for path, text in ((os.path.join(model_dir, 'model.config'), model_config(marker_id)),
                       (os.path.join(model_dir, 'model.sdf'), model_sdf(marker_id)),
                       (os.path.join(scripts, 'tag.material'), material_script(marker_id))):
        with open(path, 'w') as f:
            f.write(text)
    return model_dir


def write_models(out_dir, ids=DEFAULT_IDS, marker_px=MARKER_PIXELS, border_px=BORDER_PIXELS,
                 progress=None):
    """Write the models of ``ids``; ``progress(fraction)`` after each. Returns their dirs."""
    ids = list(ids)
    out = []
    for i, marker_id in enumerate(ids):
        out.append(write_model(out_dir, marker_id, marker_px, border_px))
        if progress is not None:
            progress((i + 1) / float(len(ids)))
    return out


# -- the worlds -------------------------------------------------------------------

def _comment(text):
    """``text`` made safe inside an XML comment (no ``--``, which XML forbids there)."""
    text = str(text)
    while '--' in text:
        text = text.replace('--', '- -')
    return text


def world_sdf(world, source=None):
    """Text of a Gazebo world for a :class:`~ar_markers_correction.sim.world.World` (module
    docstring).

    Parameters
    ----------
    world : World
    source : str, optional
        Where the world came from, named in the header comment (default ``world.source``).
    """
    source = world.source if source is None else source
    arena = world.arena or {}
    cx = 0.5 * (arena.get('x_min', 0.0) + arena.get('x_max', 0.0))
    cy = 0.5 * (arena.get('y_min', 0.0) + arena.get('y_max', 0.0))
    lines = [
        '<?xml version="1.0"?>',
        '<!-- Generated by scripts/generate_aruco_models from %s: regenerate, do not edit.'
        % _comment(source),
        '     %s' % _comment(world.description.strip() or world.name),
        '     Each tag model is included at its marker position (the centre of the printed',
        '     face, m) with the yaw of its facing (rad), the direction the face looks at.',
        '     The tag models must be on the path: export GAZEBO_MODEL_PATH=<models dir>',
        '-->',
        '<sdf version="1.6">',
        '  <world name="%s">' % escape(world.name, {'"': '&quot;'}),
        '    <include>',
        '      <uri>model://sun</uri>',
        '    </include>',
        '    <include>',
        '      <uri>model://ground_plane</uri>',
        '    </include>',
        '    <gui>',
        '      <camera name="user_camera">',
        '        <pose>%s</pose>' % _pose((cx, cy - 4.0, 4.0), (0.0, 0.75, math.pi / 2.0)),
        '      </camera>',
        '    </gui>',
    ]
    for m in world.markers:
        lines += [
            '    <!-- marker %d: (%s, %s, %s) m, facing %s deg (%s) -->'
            % (m.id, _num(m.x), _num(m.y), _num(m.z), _num(round(math.degrees(m.facing), 6)),
               _comment(m.wall)),
            '    <include>',
            '      <uri>model://%s</uri>' % model_name(m.id),
            '      <name>%s</name>' % model_name(m.id),
            '      <static>true</static>',
            '      <pose>%s</pose>' % _pose((m.x, m.y, m.z), (0.0, 0.0, m.facing)),
            '    </include>',
        ]
    lines += ['  </world>', '</sdf>', '']
    return '\n'.join(lines)


def write_world(world, path, source=None):
    """Write :func:`world_sdf` to ``path`` (directories created)."""
    d = os.path.dirname(path)
    if d and not os.path.isdir(d):
        os.makedirs(d)
    with open(path, 'w') as f:
        f.write(world_sdf(world, source))
    return path
