"""Where the package's files are: the source tree (a clone) or the installed share directory."""
import os

#: The repository root of a source checkout: src/ar_markers_correction/paths.py → ../../
SOURCE_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__))))


def package_root():
    """The source tree (the directory of package.xml), or None when installed."""
    return SOURCE_ROOT if os.path.isfile(os.path.join(SOURCE_ROOT, 'package.xml')) else None


def share_path(*parts):
    """``parts`` under the package's root: the source tree first, else the share directory
    rospkg finds (an installed package). Returns the path even if it does not exist."""
    root = package_root()
    if root is None:
        try:
            import rospkg   # not a ROS runtime import: a file-system lookup
            root = rospkg.RosPack().get_path('ar_markers_correction')
        except Exception:  # noqa: B902 - no ROS, or the package is not on ROS_PACKAGE_PATH
            root = SOURCE_ROOT
    return os.path.join(root, *parts)
