"""Manufacturing tolerances: the pose error of a robot built off its drawing.

The thesis designs for one error source, the actuators' angle error eps.  This package
adds the others a built Delta has: every parameter of the robot model
:mod:`deltalib.robot` may differ from the reference (the drawing's nominal robot, or any
robot as built) while the controller keeps the reference model.

**Model** (:mod:`.model`).  A deviation ``q`` (33,) changes the reference robot's 33
parameters (the order of :data:`deltalib.robot.NAMES`; radians for angles).  The
controller commands theta = IK_reference(P); the built robot goes to FK_built(theta),
and the pose error is

    e(P, q) = FK_built(IK_reference(P)) - P

(in the assembly mode of the commanded point).  The actuator error of the thesis is the
deviation of theta0.  After homing (:func:`homed_error`) the constant translation
e(H, q) at the home point is removed: e(P, q) - e(H, q).

**Tolerances.**  A tolerance vector ``tol`` (33,) bounds each deviation: |q_j| <= tol_j.
:func:`tolerance_vector` builds it by parameter class (:data:`CLASSES`): ``length`` (a,
b, R, r), ``angle`` (the base joints' phi), ``eps`` (theta0), ``height`` (h, hp), ``tilt``
(the actuator axes' two tilts) and ``platform_angle`` (psi).

**Estimators** of the largest |e_x|, |e_y|, |e_z| and |e| over the tolerance box:

* :func:`linear` -- first order, from the analytic sensitivity de/dq
  (:func:`sensitivity`, :func:`deltalib.robot.pose_sensitivity`);
* :func:`worst_case` -- a search of the maximum over the box (first-order vertices, an
  ascent over the vertices, a bounded local ascent into the interior): what is *found*,
  a lower bound of the true maximum;
* :func:`monte_carlo` -- N seeded samples, uniform or truncated normal (sigma = tol / 3);
* :func:`certified` -- what is *proved*: a guaranteed upper bound by interval analysis
  (codac), at a point or over a box W_P, for every class (raw errors).

Every leg parameter acts on the pose through one scalar, the change l_i of leg i's
"effective distal length" along the unit vector n_i of B_iC_i: to first order
e = Jp^-1 l with l_i = sum_p k_ip q_ip (see :func:`leg_factors`).  That structure makes
the first-order maxima exact over 8 sign patterns instead of 2^m vertices.

**Workspace level** (:mod:`.allowable`, :mod:`.allocation`).  :func:`allowable_length`
is the manufacturing Level 2: the largest uniform tolerance T_d meeting accuracy targets
over W_P (Brent's method); :func:`tradeoff` gives T_d against the actuator error eps;
:func:`class_budget` each class's share of the error and T_d without it;
:func:`allocate` a tolerance per class at the least cost (exact for the first-order
problem, with a duality certificate; then checked with the worst case).

The modules: :mod:`.model` (the toleranced robot), :mod:`.estimators` (first order and
worst case), :mod:`.montecarlo`, :mod:`.bound` (the certified bound), :mod:`.allowable`,
:mod:`.allocation`.  The compiled kernels are :mod:`deltalib.kernels.tolerance`.
Lengths are in the robot's unit, angles in radians.
"""

from .allocation import DEFAULT_COSTS, Allocation, allocate, solve_allocation
from .allowable import (DEFAULT_GRID, Allowable, Budget, allowable_length, class_budget,
                        prescribed_points, tradeoff, workspace_estimates)
from .bound import Certificate, certified
from .estimators import AUTO_MIN_WORK, Estimate, WorstCase, linear, worst_case
from .model import (ANGULAR_CLASSES, CLASS_OF, CLASS_UNITS, CLASSES, CLASSIC, KIND, LEG, LEG_SIGNS,
                    N_PARAMETERS, PARAMETERS, Reference, built_fk, built_joints, check_tolerances,
                    class_mask, class_tolerances, deviation, from_classic, home_point, homed_error,
                    leg_factors, pose_error, reference, sensitivity, tolerance_vector)
from .montecarlo import QUANTILES, MonteCarlo, monte_carlo, sample_deviations

__all__ = [
    "PARAMETERS", "LEG", "KIND", "N_PARAMETERS", "CLASSES", "CLASS_OF", "CLASS_UNITS",
    "ANGULAR_CLASSES", "CLASSIC", "LEG_SIGNS", "DEFAULT_GRID", "AUTO_MIN_WORK", "QUANTILES",
    "DEFAULT_COSTS", "Estimate", "WorstCase", "MonteCarlo", "Certificate", "Allowable",
    "Budget", "Allocation", "Reference", "reference", "tolerance_vector", "class_tolerances",
    "class_mask", "deviation", "from_classic", "check_tolerances", "built_fk", "built_joints",
    "pose_error", "homed_error", "home_point", "sensitivity", "leg_factors", "linear",
    "worst_case", "monte_carlo", "sample_deviations", "certified",
    "workspace_estimates", "prescribed_points", "allowable_length", "tradeoff",
    "class_budget", "allocate", "solve_allocation",
]
