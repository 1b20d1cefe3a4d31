"""The package's layout as a rule: the ROS-free folders import no ROS (at import time or
lazily in a function), there is no import cycle, setup.py lists every subpackage, and every
executable of scripts/ is a shim."""
import ast
import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG_DIR = os.path.join(ROOT, 'src', 'ar_markers_correction')
PKG = 'ar_markers_correction'
#: Subpackages that must run without ROS (numpy, OpenCV, yaml only).
ROS_FREE = ('filters', 'core', 'vision', 'sim', 'evaluation', 'datasets', 'calibration')
#: The ROS side: may import ROS.
ROS_SIDE = ('nodes', 'tools')
#: Modules that must run without ROS although they sit elsewhere (the options of the nodes).
ROS_FREE_MODULES = ('ar_markers_correction.paths', 'ar_markers_correction.nodes.params')
ROS_MODULES = ('rospy', 'rosbag', 'tf2_ros', 'tf', 'rostest', 'roslaunch', 'message_filters',
               'cv_bridge', 'actionlib', 'dynamic_reconfigure', 'diagnostic_updater')


def modules():
    """``{dotted name: path}`` of every module of the package."""
    out = {}
    for dp, _, files in os.walk(PKG_DIR):
        for f in files:
            if f.endswith('.py'):
                rel = os.path.relpath(os.path.join(dp, f), os.path.join(ROOT, 'src'))[:-3]
                name = rel.replace(os.sep, '.')
                out[name[:-len('.__init__')] if name.endswith('.__init__') else name] = \
                    os.path.join(dp, f)
    return out


def imports(name, path):
    """Every module ``name`` imports, anywhere in the file (absolute dotted names)."""
    tree = ast.parse(open(path).read(), path)
    package = name if path.endswith('__init__.py') else name.rpartition('.')[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                mod = '.'.join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            out.add(mod)
            out.update('%s.%s' % (mod, a.name) for a in node.names)
    return out


def is_ros(mod):
    top = mod.split('.')[0]
    return top in ROS_MODULES or top.endswith('_msgs') or top.endswith('_srvs') or \
        '.msg' in mod or '.srv' in mod or mod.endswith('.msg') or mod.endswith('.srv')


def ros_free(name):
    parts = name.split('.')
    return (len(parts) >= 2 and parts[1] in ROS_FREE) or name in ROS_FREE_MODULES or name == PKG


def find_cycles(graph):
    """Import cycles of ``graph`` (``{module: set of modules it imports}``), each as a list
    ``[a, b, ..., a]``; edges to a module's own parent package are ignored (a package's
    ``__init__`` importing its modules is no cycle)."""
    graph = dict((n, set(m for m in deps if not n.startswith(m + '.')))
                 for n, deps in graph.items())
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                cycles.append(stack[stack.index(m):] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2
    for n in sorted(graph):
        if n not in state:
            visit(n)
    return cycles


def test_the_ros_free_folders_import_no_ros_module():
    bad = []
    for name, path in sorted(modules().items()):
        if ros_free(name):
            bad += ['%s imports %s' % (name, m) for m in sorted(imports(name, path)) if is_ros(m)]
    assert not bad, '\n'.join(bad)


def test_the_ros_free_folders_import_only_ros_free_package_modules():
    mods = modules()
    bad = []
    for name, path in sorted(mods.items()):
        if ros_free(name):
            for m in imports(name, path):
                if m.startswith(PKG + '.') and m in mods and not ros_free(m):
                    bad.append('%s imports %s' % (name, m))
    assert not bad, '\n'.join(bad)


def test_every_folder_is_either_ros_free_or_ros_side():
    folders = set(n.split('.')[1] for n in modules() if n.count('.') >= 1)
    folders = set(f for f in folders if os.path.isdir(os.path.join(PKG_DIR, f)))
    assert folders == set(ROS_FREE) | set(ROS_SIDE), folders ^ (set(ROS_FREE) | set(ROS_SIDE))


def test_no_tool_imports_a_node_module():
    bad = []
    for name, path in sorted(modules().items()):
        if name.startswith(PKG + '.tools.'):
            bad += ['%s imports %s' % (name, m) for m in sorted(imports(name, path))
                    if m.startswith(PKG + '.nodes.') and m.rpartition('.')[2].endswith('_node')]
    assert not bad, '\n'.join(bad)


def test_the_package_has_no_import_cycle():
    mods = modules()
    graph = dict((n, set(m for m in imports(n, p) if m in mods and m != n))
                 for n, p in mods.items())
    cycles = find_cycles(graph)
    assert not cycles, '\n'.join(' -> '.join(c) for c in cycles)


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c', 'a']]
    assert find_cycles({'p.x': {'p'}, 'p': {'p.x'}}) == []     # a package and its module
    assert find_cycles({'a': {'b'}, 'b': set()}) == []


def test_the_checker_sees_a_violation():
    """The walker itself: a lazy rospy import inside a function is found."""
    import tempfile
    with tempfile.NamedTemporaryFile('w', suffix='.py', delete=False) as f:
        f.write('def f():\n    import rospy\n    from geometry_msgs.msg import Point\n'
                '    from .. import nodes\n')
    try:
        found = imports('ar_markers_correction.core.x', f.name)
    finally:
        os.unlink(f.name)
    assert 'rospy' in found and 'geometry_msgs.msg' in found and is_ros('geometry_msgs.msg')
    assert 'ar_markers_correction.nodes' in found
    assert ros_free('ar_markers_correction.core.pipeline')
    assert ros_free('ar_markers_correction.nodes.params')
    assert not ros_free('ar_markers_correction.nodes.ekf_node')


def test_setup_py_lists_every_subpackage():
    text = open(os.path.join(ROOT, 'setup.py')).read()
    listed = set(re.findall(r"'(ar_markers_correction(?:\.\w+)*)'", text))
    folders = set(n for n, p in modules().items() if p.endswith('__init__.py'))
    assert listed == folders
    assert not any(n.split('.')[-1] in ('msg', 'srv') for n in folders)


def test_every_script_is_a_shim():
    scripts = os.path.join(ROOT, 'scripts')
    long = []
    for f in sorted(os.listdir(scripts)):
        path = os.path.join(scripts, f)
        code = [line for line in open(path).read().splitlines()
                if line.strip() and not line.lstrip().startswith('#')]
        tree = ast.parse('\n'.join(code))
        body = [n for n in tree.body if not (isinstance(n, ast.Expr) and isinstance(
            getattr(n, 'value', None), (ast.Str, ast.Constant)))]
        if len(body) > 8 or any(isinstance(n, (ast.FunctionDef, ast.ClassDef)) for n in body):
            long.append(f)
    assert not long, 'not a shim: %s' % ', '.join(long)
