"""Status codes of a point, computed by both backends (kernels and numpy reference path),
the tolerances both apply, and the kinds of evaluation of the kernels.

A status is a small integer per point; 0 is a good point.  The codes are plain numbers so
that the kernels can keep them in float64 lanes and the numpy path in int8 arrays;
:func:`deltalib.errors.raise_first` turns the first bad one into the exception.
"""

#: A good point.
OK = 0
#: Leg 1, 2 or 3 cannot reach the point (inverse kinematics has no real root); the code
#: is the leg number, so ``UNREACHABLE_1 + leg - 1``.
UNREACHABLE_1 = 1
UNREACHABLE_2 = 2
UNREACHABLE_3 = 3
#: A type I singularity (a leg stretched or folded, or a distal link along its motor axis:
#: min_i |J_theta,ii| / a <= tolerance).
SINGULAR_I = 4
#: A type II singularity (distal links parallel to one plane: |det Jp| <= tolerance).
SINGULAR_II = 5
#: The legs cannot close: the three spheres of forward kinematics do not meet (for the
#: geometric error model: a corner of the input box theta_0 +/- eps).
NO_ASSEMBLY = 6
#: The legs cannot close because the three sphere centres are collinear.
COLLINEAR = 7
#: A coordinate is NaN or infinite.
NONFINITE = 8

#: Classes of bad status in the order they are reported: the first point of the first
#: class present is named (input validation, then reachability, then singularity, then
#: assembly), as the numpy reference path checks them in turn over the whole input.
PRECEDENCE = ((NONFINITE,), (UNREACHABLE_1, UNREACHABLE_2, UNREACHABLE_3),
              (SINGULAR_I, SINGULAR_II), (NO_ASSEMBLY, COLLINEAR))

#: Kinds of per-point evaluation of the kernels (:func:`deltalib.kernels.point.eval_chunk`
#: for a drawing, :func:`deltalib.kernels.robot.eval_chunk` for a robot as built, given by
#: its leg table).
STIFFNESS = 0  # kappa_s, eta_s (eqs. 3.8, 3.10); parameter k
ERRORS = 1  # dx, dy, dz, overall of Algorithm 1; parameters cos eps, sin eps
ROBOT_STIFFNESS = 2  # STIFFNESS of a robot as built
ROBOT_ERRORS = 3  # ERRORS of a robot as built
ROBOT_REACH = 4  # the torus functions h_1, h_2, h_3 of a robot as built (eq. 2.39)
#: Values each kind computes per point.
NVALUES = (2, 4, 2, 4, 3)

#: Points per chunk of the kernels: a chunk's scratch arrays stay in the L1 cache.
CHUNK = 256

# --- tolerances, shared by the kernels and the numpy reference path -----------------------
#: Threshold below which a normalised singularity measure counts as singular.
SINGULAR_TOL = 1e-9
#: A point is reachable while the discriminant D of eq. 2.9 is at least -REACH_TOL times
#: the scale E^2 + F^2 (points on the boundary of W, D = 0 up to rounding, are reachable).
REACH_TOL = 1e-12
#: Forward kinematics: the sphere centres count as collinear when |d|^2 <= COLLINEAR_TOL a^4,
#: d = (S_2 - S_1) x (S_3 - S_1).
COLLINEAR_TOL = 1e-24

# --- the pruned stiffness reduction (kernels/pruning.py and the numpy path's twin) --------
#: Relative margin by which a block's bounds must clear the extremum found so far for the
#: block to be skipped: covers the rounding of either path's indices at a well-conditioned
#: point (below 1e-13 where tests/test_pruning.py measures it).
PRUNE_MARGIN = 1e-6
#: Points of a leaf block along x, y, z: 8 x 4 x 2 = 64 points; a parent block is 2 x 2 x 2
#: leaves.  Thin in z, along which the indices of a Delta vary fastest: over the case
#: study's W_P, a block of 8 x 8 x 4 points of a random design's grid is pruned 90 % of
#: the time, one of 8 x 8 x 8 points 62 %, and boxes cost alike whatever their size.
PRUNE_LEAF = (8, 4, 2)
