"""The Delta robot's geometry G = (a, b, R, r) (thesis section 2.4, Fig. 2-5).

Conventions (``CONVENTIONS.md``): leg *i* sits at ``PHI[i]`` = 0, 120, 240 degrees about
the base centre O; the frame O-xyz has z positive towards the end-effector (downwards);
the actuated angle theta_1i is measured from the outward horizontal axis x_i to A_iB_i,
positive downwards.  Lengths carry the user's unit (the case study uses cm); angles are
radians inside the library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import GeometryError, InputError, raise_first
from .kernels.status import NONFINITE

__all__ = ["Geometry", "PHI", "as_points", "as_angles"]

#: Angular positions phi_i of the three legs about the base centre, radians.
PHI = np.deg2rad([0.0, 120.0, 240.0])
_COS = np.cos(PHI)
_SIN = np.sin(PHI)
_COS[1:] = [-0.5, -0.5]  # exact values, so that the 120-degree symmetry holds to the last bit
_SIN[1:] = [math.sqrt(3.0) / 2.0, -math.sqrt(3.0) / 2.0]
#: Outward unit vectors e_i (rows) of the three legs, in the base frame.
E = np.stack([_COS, _SIN, np.zeros(3)], axis=1)
#: Unit vectors f_i along the three actuated joint axes (v axis of the uvw frame, eq. 2.1).
F = np.stack([-_SIN, _COS, np.zeros(3)], axis=1)


@dataclass(frozen=True)
class Geometry:
    """Design vector of a 3-RSS Delta robot, always passed by name.

    Parameters
    ----------
    a : float
        Proximal (upper, actuated) link length, length unit.
    b : float
        Distal (parallelogram) link length, length unit.
    R : float
        Base radius: distance from O to the centre A_i of revolute joint i, length unit.
    r : float
        Platform radius: distance from P to the mid-point of the distal pair of leg i.

    The geometry must be able to assemble at theta = 0 with the platform below the
    base, i.e. ``b > |R + a - r|``.  Invalid values raise :class:`GeometryError`
    naming the field and its value.

    Examples
    --------
    >>> g = Geometry(a=30, b=70, R=20, r=10)
    >>> g.home  # end-effector position with every theta_1i = 0
    array([ 0.        ,  0.        , 57.44562647])
    """

    a: float
    b: float
    R: float
    r: float

    def __post_init__(self) -> None:
        for name in ("a", "b", "R", "r"):
            value = getattr(self, name)
            try:
                fvalue = float(value)
            except (TypeError, ValueError):
                raise GeometryError(f"geometry field {name}={value!r} is not a number") from None
            if not math.isfinite(fvalue):
                raise GeometryError(f"geometry field {name}={value!r} is not finite")
            if fvalue <= 0.0:
                raise GeometryError(f"geometry field {name}={value!r} must be positive")
            object.__setattr__(self, name, fvalue)
        reach = self.R + self.a - self.r
        if self.b <= abs(reach):
            raise GeometryError(
                f"geometry a={self.a:g}, b={self.b:g}, R={self.R:g}, r={self.r:g} cannot assemble "
                f"at theta = 0: need b > |R + a - r| = {abs(reach):g}"
            )

    @property
    def home(self) -> np.ndarray:
        """End-effector position (x, y, z) with all theta_1i = 0, length unit."""
        reach = self.R + self.a - self.r
        return np.array([0.0, 0.0, math.sqrt(self.b**2 - reach**2)])

    def as_dict(self) -> dict[str, float]:
        """The four fields by name, e.g. for JSON."""
        return {"a": self.a, "b": self.b, "R": self.R, "r": self.r}

    def scaled(self, factor: float) -> "Geometry":
        """The same robot with every length multiplied by ``factor`` (a change of unit)."""
        return Geometry(a=self.a * factor, b=self.b * factor, R=self.R * factor, r=self.r * factor)


def _as_triples(values, name: str, what: str, flat: bool = False) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise InputError(f"{name} must have shape (..., 3) ({what}); got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise_first(np.where(bad.any(axis=-1), NONFINITE, 0), arr, name=name, flat_message=flat)
    return arr


def as_points(points, name: str = "points", *, flat: bool = False) -> np.ndarray:
    """Validate an (..., 3) array of end-effector positions (x, y, z), finite.

    A non-finite point raises :class:`InputError` naming its index: the n-d index, or with
    ``flat`` the flat index ``(i,)`` (the reductions over a point set name that one)."""
    return _as_triples(points, name, "x, y, z per point", flat)


def as_angles(theta, name: str = "theta") -> np.ndarray:
    """Validate an (..., 3) array of actuated angles (theta_11, theta_12, theta_13), radians."""
    return _as_triples(theta, name, "theta_11, theta_12, theta_13 in radians")
