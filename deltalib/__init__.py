"""deltalib: accuracy-based design of 3-RSS Delta parallel robots.

A small library behind an executable book that follows M. Ghazi's thesis *Accuracy Based
Design of DELTA Parallel Manipulator* (NUST, 2018): kinematics (chapter 2), stiffness
(chapter 3), Jacobian and geometric error models (chapter 4) and the bi-level design
(chapters 5-6).  Geometry is passed by name::

    >>> from deltalib import Geometry, ik, fk
    >>> g = Geometry(a=30, b=70, R=20, r=10)
    >>> fk(g, ik(g, [0.0, 5.0, 70.0])).round(12)
    array([ 0.,  5., 70.])

Importing the package imports nothing but the standard library: the names below and the
submodules load when first used, so that the command line's entry point
(:mod:`deltalib.entry`) installs its signal handlers before numpy is imported.
"""

from importlib import import_module as _import_module
from importlib.util import find_spec as _find_spec

__all__ = [
    "Geometry", "ik", "fk", "jacobian", "singularity_measures",
    "DeltaError", "GeometryError", "InputError", "UnreachableError", "AssemblyError",
    "SingularityError",
]
__version__ = "0.1.0"

#: Where each name of ``__all__`` is defined.
_HOMES = {"Geometry": "geometry", "ik": "kinematics", "fk": "kinematics", "jacobian": "kinematics",
          "singularity_measures": "kinematics", "DeltaError": "errors", "GeometryError": "errors",
          "InputError": "errors", "UnreachableError": "errors", "AssemblyError": "errors",
          "SingularityError": "errors"}


def __getattr__(name: str):
    """A name of ``__all__``, or a submodule (``deltalib.kinematics``), imported on first use."""
    if name in _HOMES:
        value = getattr(_import_module(f".{_HOMES[name]}", __name__), name)
        globals()[name] = value
        return value
    if not name.startswith("_") and _find_spec(f"{__name__}.{name}") is not None:
        return _import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
