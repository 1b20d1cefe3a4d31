# Do not run this by hand: catkin_python_setup() in CMakeLists.txt uses it.
# test/test_layering.py checks that this list is every folder of src/ar_markers_correction.
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(
    packages=[
        'ar_markers_correction',
        'ar_markers_correction.calibration',
        'ar_markers_correction.core',
        'ar_markers_correction.datasets',
        'ar_markers_correction.evaluation',
        'ar_markers_correction.evaluation.grader',
        'ar_markers_correction.filters',
        'ar_markers_correction.nodes',
        'ar_markers_correction.sim',
        'ar_markers_correction.tools',
        'ar_markers_correction.vision',
    ],
    package_dir={'': 'src'},
))
