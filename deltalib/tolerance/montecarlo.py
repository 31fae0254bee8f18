"""Monte Carlo over the tolerance box: seeded samples of built robots, their largest
errors and quantiles per point (raw, or after homing)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import backend as _backend
from .. import budget as _budget
from .. import interrupt
from ..errors import InputError
from ..geometry import as_points
from .estimators import Estimate, Problem, _chunks, _resolve
from .model import CLASSIC, N_PARAMETERS, check_tolerances, reference

__all__ = ["QUANTILES", "MonteCarlo", "sample_deviations", "monte_carlo"]

#: Quantiles the Monte Carlo estimator reports.
QUANTILES = (0.5, 0.9, 0.99)
_DISTRIBUTIONS = ("uniform", "normal")
#: Built robots (points x samples) per call of the compiled Monte Carlo: a call is
#: not interruptible, so a signal waits at most one call (about 0.3 s on two cores).
MC_CALL_ROBOTS = 1 << 20
#: The entries drawn after the classic 18 (so that their draws are as before).
_LATER = np.setdiff1d(np.arange(N_PARAMETERS), CLASSIC)


class MonteCarlo(NamedTuple):
    """Result of :func:`monte_carlo`.

    ``estimate``: the largest sampled errors; ``quantiles``: {0.5, 0.9, 0.99 ->
    :class:`Estimate`} of |e_x|, |e_y|, |e_z|, |e| over the samples; ``samples``: N.
    """

    estimate: Estimate
    quantiles: dict
    samples: int


def _draw(rng, n, k, distribution):
    if distribution == "uniform":
        return rng.uniform(-1.0, 1.0, (n, k))
    u = rng.normal(0.0, 1.0 / 3.0, (n, k))
    out = np.abs(u) > 1.0
    while out.any():
        u[out] = rng.normal(0.0, 1.0 / 3.0, int(out.sum()))
        out = np.abs(u) > 1.0
    return u


def sample_deviations(tol, samples: int, *, seed=0, distribution: str = "uniform") -> np.ndarray:
    """``samples`` deviation vectors (samples, 33) within the tolerance box, seeded.

    ``"uniform"``: each q_j uniform in [-tol_j, tol_j].  ``"normal"``: each q_j normal with
    sigma_j = tol_j / 3, truncated at +/- tol_j (redrawn outside).  The 18 entries of
    a, b, R, r, phi, theta0 are drawn first, in the order (a, b, R, r, phi, theta0) x legs,
    then the others (h, the tilts, psi, hp) only when one of them has a tolerance: the
    samples of the lengths, base angles and actuators are the same whatever the other
    tolerances."""
    if distribution not in _DISTRIBUTIONS:
        raise InputError(f"distribution={distribution!r}: choose 'uniform' or 'normal'")
    if int(samples) != samples or int(samples) < 1:
        raise InputError(f"samples={samples!r} must be a positive integer")
    t = np.asarray(tol, float)
    if t.shape != (N_PARAMETERS,):
        raise InputError(f"tolerances must be a vector of {N_PARAMETERS} values; got shape {t.shape}")
    rng = np.random.default_rng(seed)
    n = int(samples)
    u = np.zeros((n, N_PARAMETERS))
    u[:, CLASSIC] = _draw(rng, n, len(CLASSIC), distribution)
    if np.any(t[_LATER] > 0):
        u[:, _LATER] = _draw(rng, n, len(_LATER), distribution)
    return u * t


def monte_carlo(model, points, tol, *, samples: int = 1000, seed=0, distribution: str = "uniform",
                homed: bool = False, backend: str = "auto") -> MonteCarlo:
    """Monte Carlo estimate: the errors of ``samples`` built robots drawn within the
    tolerance box (:func:`sample_deviations`, the same draws at every point), per point:
    the largest sampled |e_x|, |e_y|, |e_z|, |e| and their quantiles :data:`QUANTILES`.
    The maximum is a lower bound of the worst case; the quantiles say how likely large
    errors are.  ``homed``: the errors after homing.  ``backend`` as in
    :func:`deltalib.tolerance.worst_case`; the compiled path reduces in the kernel (no
    n x N array of errors)."""
    ref = reference(model)
    t = check_tolerances(ref, tol)
    # per sample: the draws, a leg table, a row of errors per thread (~2.5 kB)
    _budget.check_grid("the Monte Carlo", int(samples) if isinstance(samples, (int, np.integer)) and samples > 0
                       else 1, 2500, unit="samples")
    q = sample_deviations(t, samples, seed=seed, distribution=distribution)
    P0 = as_points(points)
    bk = _resolve(backend, float(len(q)) * P0[..., 0].size)
    shape = P0.shape[:-1]
    prob = Problem(ref, P0.reshape(-1, 3), t, homed=homed, backend=bk)
    P = prob.P
    mx = np.zeros((len(P), 4))
    qs = np.zeros((len(QUANTILES), len(P), 4))
    if bk == "numba":
        kern = _backend.kernels("tolerance")
        cols = np.flatnonzero(np.any(q != 0.0, axis=0)).astype(np.int64)
        Q = np.ascontiguousarray(q[None][..., cols])
        ok = np.ones(len(P), dtype=bool)
        with interrupt.compiled():  # the robots' leg tables, once
            tables = kern.mc_tables(ref.base, ref.trig, Q, cols, prob.H, prob.thH, prob.homed)
        # then the points in bounded calls, a safe point between two (the points are independent)
        for sl in _chunks(len(P), len(q), budget=MC_CALL_ROBOTS):
            with interrupt.compiled():
                mx[sl], qs[:, sl], ok[sl] = kern.mc_reduce(ref.base, ref.trig, P[sl], prob.theta[sl], Q, cols,
                                                           prob.H, prob.thH, prob.homed, np.array(QUANTILES),
                                                           tables=tables)
        if not ok.all():
            i = int(np.argmin(ok))
            prob.on("numpy").values(slice(i, i + 1), q[:, prob.active])  # raises by name
    else:
        for sl in _chunks(len(P), len(q)):
            vals = prob.values(sl, q[:, prob.active])  # (n', N, 4)
            mx[sl] = vals.max(axis=1)
            qs[:, sl] = np.quantile(vals, QUANTILES, axis=1)
    est = Estimate(*(mx[:, o].reshape(shape) for o in range(4)))
    quant = {p: Estimate(*(qs[i, :, o].reshape(shape) for o in range(4))) for i, p in enumerate(QUANTILES)}
    return MonteCarlo(est, quant, len(q))
