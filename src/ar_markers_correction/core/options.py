"""Options tables: every tunable of a component with its default, its documentation and the
values it accepts, declared once beside the code that reads it.

A component declares an :class:`OptionTable`; the node reads each key as a ROS parameter
(``ros_util.get_params(table.defaults())``), ``config/*.yaml`` holds the same defaults and
``docs/parameters.md`` the same documentation (``test/test_options.py`` checks all three
against the tables). ``merge`` turns user overrides into a complete, checked parameter dict.
"""
import collections
import numbers

import numpy as np

_Option = collections.namedtuple('Option', ['name', 'default', 'doc', 'choices', 'shape',
                                            'group', 'experimental'])


class Option(_Option):
    """One option: ``name``, ``default``, ``doc`` (one line, with the unit), ``choices``
    (the allowed values of a mode, or None), ``shape`` (the length of a vector option, or
    None), ``group`` (the feature it belongs to) and ``experimental`` (off by default and
    kept for comparisons or studies, not for the robot)."""

    def check(self, value):
        """``value`` if it is acceptable for this option; ValueError otherwise."""
        if self.choices is not None and value not in self.choices:
            raise ValueError('%s must be one of %s, got %r'
                             % (self.name, ', '.join(repr(c) for c in self.choices), value))
        if self.shape is not None:
            try:
                arr = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                arr = None
            if arr is None or arr.shape != (self.shape,):
                raise ValueError('%s must be %d numbers, got %r' % (self.name, self.shape, value))
        elif isinstance(self.default, numbers.Real) and not isinstance(self.default, bool) and (
                isinstance(value, bool) or not isinstance(value, numbers.Real)):
            raise ValueError('%s must be a number, got %r' % (self.name, value))
        return value


def option(name, default, doc, choices=None, shape=None, group='', experimental=False):
    """An :class:`Option` (keyword-friendly constructor)."""
    if choices is not None:
        choices = tuple(choices)
    return Option(name, default, doc, choices, shape, group, bool(experimental))


class OptionTable(object):
    """An ordered set of :class:`Option` s of one component (``title``: its name)."""

    def __init__(self, title, options):
        self.title = title
        self.options = collections.OrderedDict()
        for opt in options:
            if opt.name in self.options:
                raise ValueError('option %r declared twice in %s' % (opt.name, title))
            self.options[opt.name] = opt

    def __iter__(self):
        return iter(self.options.values())

    def __contains__(self, name):
        return name in self.options

    def __getitem__(self, name):
        return self.options[name]

    def __len__(self):
        return len(self.options)

    def names(self):
        return list(self.options)

    def defaults(self):
        """``OrderedDict`` name → default (a copy: lists are copied too)."""
        return collections.OrderedDict(
            (o.name, list(o.default) if isinstance(o.default, (list, tuple)) else o.default)
            for o in self)

    def merge(self, params=None):
        """The defaults overridden by ``params`` (a dict), each value checked; an unknown
        key raises ValueError naming the known ones."""
        out = self.defaults()
        for key, value in (params or {}).items():
            if key not in self.options:
                raise ValueError('unknown %s parameter %r (known: %s)'
                                 % (self.title, key, ', '.join(self.options)))
            out[key] = self.options[key].check(value)
        return out


def combine(title, *tables):
    """One table of all the options of ``tables`` (a name declared twice raises)."""
    return OptionTable(title, [o for t in tables for o in t])
