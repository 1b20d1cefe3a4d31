# Do not run this by hand: catkin_python_setup() in CMakeLists.txt uses it.
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(
    packages=['ar_markers_correction', 'ar_markers_correction.filters'],
    package_dir={'': 'src'},
))
