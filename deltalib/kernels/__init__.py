"""The kernel layer: arithmetic on raw arrays, below the models.

Nothing here knows of :class:`~deltalib.geometry.Geometry`, of validation or of
exceptions: the functions take floats (a, b, R, r) and float64 arrays and return arrays,
among them a small integer status per point (:mod:`.status`).  The models
(:mod:`deltalib.kinematics`, :mod:`deltalib.stiffness`, :mod:`deltalib.accuracy`) validate
their inputs, call these kernels through :mod:`deltalib.backend`, and turn a bad status
into an exception with :func:`deltalib.errors.raise_first`.

Modules (each imports only numpy, numba, math and its siblings):

* :mod:`.status`  -- the status codes, shared with the numpy reference path (no numba);
* :mod:`.jit`     -- the numba decorators (the one place numba is imported);
* :mod:`.point`   -- scalar per-point arithmetic: pose and inverse kinematics with the
  half-angle root, Jacobian factors, stiffness eigenvalues in closed form, forward
  kinematics of the eight corners of Algorithm 1, and the chunk loops over them;
* :mod:`.grids`   -- where the points come from: a point array, a grid (with its y-mirror
  half) or the axes of a regular grid;
* :mod:`.drivers` -- one parallel map driver and one parallel reduction driver, and the
  Python entry points the models call;
* :mod:`.robot`   -- the robot as built (:mod:`deltalib.robot`), given by its leg table:
  per-point inverse and forward kinematics and pose, the chunk loops of its kinds for the
  drivers (stiffness, Algorithm 1, the torus test) and its usable-workspace pose check;
* :mod:`.singular`, :mod:`.tolerance` -- the usable workspace's pose check of a drawing,
  and the manufacturing-tolerance model's kernels;
* :mod:`.tmgen`, :mod:`.boxes`, :mod:`.boxes_np` -- rigorous bounds of the stiffness
  indices over a box of points (Taylor models): :mod:`.tmgen`, pure Python, generates the
  compiled :mod:`.boxes` and its numpy twin :mod:`.boxes_np` (for the reference path);
* :mod:`.pruning` -- the pruned stiffness reduction over a grid: the full pass's extrema
  from the blocks of points whose bounds can still reach them.

Importing this package does not import numba: only :mod:`.jit` does, and it is loaded
by :func:`deltalib.backend.kernels` when a model runs the numba backend.
"""
