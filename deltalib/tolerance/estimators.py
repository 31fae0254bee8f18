"""The first-order estimate and the worst case over the tolerance box.

:func:`linear` is the maximum of the linearised error over the box (exact for the
linear model, as tol -> 0 exact for the robot).  :func:`worst_case` searches the maximum
of the nonlinear error over the box: at the first-order vertices, by an ascent over the
vertices, then by a bounded local ascent that also moves coordinates into the interior of
the box (the maximum is *not* always at a vertex: where a parameter's first-order effect
vanishes the error is even in it, and its best value can be interior).  What it returns
is a value reached by an actual deviation in the box, so a lower bound of the true
maximum; :func:`deltalib.tolerance.certified` gives a guaranteed upper bound, and the
true maximum lies between the two.

Both work on the raw pose error e(P, q) or, with ``homed``, on the error after homing
e(P, q) - e(H, q) (:func:`deltalib.tolerance.homed_error`).
"""

from __future__ import annotations

import math
from itertools import product
from typing import NamedTuple

import numpy as np
from scipy import optimize

from .. import backend as _backend
from .. import interrupt
from ..errors import DeltaError
from ..geometry import as_points
from .model import (KIND, LEG, LEG_SIGNS, N_PARAMETERS, Reference, _error_raw, active_parts,
                    _nominal_factors, _nominal_sensitivity, _raise_assembly, built_factors,
                    check_tolerances, home_point, reference, sens_matrix)

__all__ = ["Estimate", "WorstCase", "AUTO_MIN_WORK", "linear", "worst_case", "Problem"]

_METHODS = ("vertex", "enumerate", "optimize")

#: Built robots per call from which ``backend="auto"`` takes the compiled path: below it
#: the numpy path is as fast and needs no compilation.
AUTO_MIN_WORK = 2_000_000
#: Relative size of a first-order improvement that the interior ascent acts on.
KKT_RTOL = 1e-10
#: Points per step of the first-order estimate (a safe point between two steps).
LINEAR_CHUNK = 32_768
#: Iterations of the interior ascent.
ASCENT_STEPS = 16


class Estimate(NamedTuple):
    """Largest errors |e_x|, |e_y|, |e_z| and |e|, each of shape (...,), length unit."""

    dx: np.ndarray
    dy: np.ndarray
    dz: np.ndarray
    overall: np.ndarray

    def as_dict(self) -> dict:
        """The four values as floats (for one point or a reduced workspace)."""
        return {k: float(v) for k, v in zip(self._fields, self)}

    def array(self) -> np.ndarray:
        """Stacked (..., 4) array dx, dy, dz, overall."""
        return np.stack([np.asarray(v, float) for v in self], axis=-1)


class WorstCase(NamedTuple):
    """Result of :func:`worst_case`: ``estimate`` (the maxima found, (...,)),
    ``deviation`` (..., 4, 33), the deviation at which each of dx, dy, dz, overall is
    reached, and ``interior`` (..., 4): True where that deviation is not a vertex of the
    box (the local ascent moved some coordinate inside and gained)."""

    estimate: Estimate
    deviation: np.ndarray
    interior: np.ndarray


def _resolve(name: str, work: float = math.inf) -> str:
    """``"numpy"`` or ``"numba"`` for ``name`` in auto / numpy / numba
    (:func:`deltalib.backend.select`), except that ``"auto"`` takes numba only when the call
    evaluates at least :data:`AUTO_MIN_WORK` built robots (``work``).  The compiled kernels
    are :mod:`deltalib.kernels.tolerance`."""
    chosen = _backend.select(name)
    return "numpy" if name == "auto" and work < AUTO_MIN_WORK else chosen


def _chunks(n, per_point, budget=2_000_000):
    step = max(1, budget // max(per_point, 1))
    for s in range(0, n, step):
        yield slice(s, min(n, s + step))


def _objectives(e):
    """(..., 4): |e_x|, |e_y|, |e_z|, |e| of errors e (..., 3)."""
    return np.concatenate([np.abs(e), np.sqrt(np.einsum("...k,...k->...", e, e))[..., None]], axis=-1)


# --------------------------------------------------------------------------- the problem
class Problem:
    """Points, their commanded angles and the tolerance box of one estimate: evaluates
    the objectives (|e_x|, |e_y|, |e_z|, |e|, raw or after homing) and their gradients
    for deviations given in the active (non-zero tolerance) columns.

    Every evaluation is a safe point of :mod:`deltalib.interrupt` (a signal recorded is
    acted on before it, and after a compiled call): the searches of :func:`worst_case`
    (first-order vertices, the ascent over vertices, the interior ascent, the bounded
    optimisation, the enumeration) and the numpy Monte Carlo evaluate through it, in
    chunks of at most about two million built robots."""

    def __init__(self, ref: Reference, P, t, *, homed: bool = False, backend: str = "numpy") -> None:
        self.ref = ref
        self.P = np.ascontiguousarray(P, float)
        self.theta = np.ascontiguousarray(ref.ik(self.P), float)
        self.t = t
        self.active = np.flatnonzero(t > 0.0)
        self.ta = t[self.active]
        self.homed = bool(homed)
        self.H, self.thH = home_point(ref)
        self.backend = backend

    @property
    def m(self) -> int:
        return len(self.active)

    def on(self, backend: str) -> "Problem":
        """The same problem evaluated on ``backend`` ("numpy" or "numba")."""
        if backend == self.backend:
            return self
        other = object.__new__(Problem)
        other.__dict__.update(self.__dict__, backend=backend)
        return other

    def full(self, Qa) -> np.ndarray:
        """Deviations (..., 33) of active-column deviations (..., m)."""
        q = np.zeros(np.shape(Qa)[:-1] + (N_PARAMETERS,))
        q[..., self.active] = Qa
        return q

    def values(self, sl, Qa) -> np.ndarray:
        """Objectives (n', K, 4) at points ``sl`` for deviations Qa (n', K, m) or (K, m)."""
        P, th = self.P[sl], self.theta[sl]
        if self.backend == "numba":
            kern = _backend.kernels("tolerance")
            Q = np.ascontiguousarray(Qa if Qa.ndim == 3 else Qa[None], dtype=float)
            with interrupt.compiled():  # a safe point on each side of the bounded call
                e, ok = kern.errors(self.ref.base, self.ref.trig, P, th, Q, self.active.astype(np.int64),
                                    self.H, self.thH, self.homed)
            if not ok.all():
                self._raise(P, th, Qa)
            return _objectives(e)
        interrupt.check()  # a safe point before each evaluation of the numpy path
        q = active_parts(Qa, self.active)
        e, ok = _error_raw(self.ref, P[:, None, :], th[:, None, :], q, invalid="nan")
        if self.homed:
            eh, okh = _error_raw(self.ref, self.H, self.thH, q, invalid="nan")
            e, ok = e - eh, ok & okh
        if not np.all(ok):
            self._raise(P, th, Qa)
        return _objectives(e)

    def _raise(self, P, th, Qa):
        """Raise the AssemblyError of the first built robot that cannot close (numpy)."""
        q = self.full(Qa)
        _, ok = _error_raw(self.ref, P[:, None, :], th[:, None, :], q, invalid="nan")
        if not np.all(ok):
            _raise_assembly(ok, np.broadcast_to(P[:, None, :], ok.shape + (3,)), q, self.ref)
        _, ok = _error_raw(self.ref, self.H, self.thH, q, invalid="nan")
        _raise_assembly(ok, np.broadcast_to(self.H, np.shape(ok) + (3,)), q, self.ref)

    def gradient(self, idx, Qa, obj):
        """At points ``idx`` (n',) with one deviation each, Qa (n', m): the objectives
        ``obj`` (n',) and their gradients (n', m) per unit of each active deviation."""
        P, th = self.P[idx], self.theta[idx]
        if self.backend == "numba":
            kern = _backend.kernels("tolerance")
            with interrupt.compiled():
                f, G, ok = kern.gradient(self.ref.base, self.ref.trig, P, th,
                                         np.ascontiguousarray(Qa[:, None, :], dtype=float),
                                         self.active.astype(np.int64), np.ascontiguousarray(obj, dtype=np.int64),
                                         self.H, self.thH, self.homed)
            return f, G, ok
        interrupt.check()
        q = self.full(Qa)
        e, ok = _error_raw(self.ref, P, th, q, invalid="nan")
        Pb = np.where(ok[:, None], P + e, P)
        Jinv, k, det = built_factors(self.ref, Pb, th, q)
        S = sens_matrix(Jinv, k)[..., self.active]
        ok &= np.abs(det) > 1e-9
        if self.homed:
            eh, okh = _error_raw(self.ref, self.H, self.thH, q, invalid="nan")
            Hb = np.where(okh[:, None], self.H + eh, self.H)
            JH, kH, dH = built_factors(self.ref, Hb, np.broadcast_to(self.thH, Hb.shape), q)
            S = S - sens_matrix(JH, kH)[..., self.active]
            e = e - eh
            ok &= okh & (np.abs(dH) > 1e-9)
        norm = np.sqrt(np.einsum("nk,nk->n", e, e))
        w = np.zeros_like(e)
        rows = np.arange(len(obj))
        axis = obj < 3
        w[rows[axis], obj[axis]] = np.where(e[rows[axis], obj[axis]] >= 0.0, 1.0, -1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            w[~axis] = np.where(norm[~axis, None] > 0, e[~axis] / norm[~axis, None], 0.0)
        f = np.where(axis, np.abs(e[rows, np.minimum(obj, 2)]), norm)
        G = np.einsum("nc,ncm->nm", w, S)
        f = np.where(ok, f, np.nan)
        G = np.where(ok[:, None], G, np.nan)
        return f, G, ok

    def first_order(self, sl):
        """Sensitivity de/dq (n', 3, 33) of the objective's error at the reference pose
        (after homing: minus that at home)."""
        P, th = self.P[sl], self.theta[sl]
        S = _nominal_sensitivity(self.ref, P, th)
        if self.homed:
            S = S - _nominal_sensitivity(self.ref, self.H, self.thH)
        return S


# --------------------------------------------------------------------------- linear
def _first_order(Jinv, k, tol):
    """Linear estimate from Jp^-1 and the leg factors: (dx, dy, dz, overall) (..., 4) and
    the leg budgets sigma_i = sum |k_ij| tol_j (..., 3)."""
    sigma = (np.abs(k) * tol.reshape(-1, 3).T).sum(axis=-1)
    per_axis = (np.abs(Jinv) @ sigma[..., None])[..., 0]
    moves = (Jinv * sigma[..., None, :]) @ LEG_SIGNS.T                 # (..., 3 axes, 8)
    overall = np.sqrt((moves * moves).sum(axis=-2)).max(axis=-1)
    return np.concatenate([per_axis, overall[..., None]], axis=-1), sigma


def _zonotope_max(G, budget=4_000_000):
    """max |G s| over sign vectors s (the largest |v| on the zonotope with generators the
    columns of G (..., 3, m)), and a maximising s (..., m).

    The farthest point of a zonotope is a vertex whose normal cone holds its direction;
    every normal cone (a cell of the arrangement of the planes g_l . d = 0) has a corner
    d = g_i x g_j, and the cells about that corner are reached from it by the dual
    directions of g_i, g_j in the tangent plane.  So the vertices are the sign vectors at
    the corners of all pairs, four each (generators parallel to g_i or g_j take their
    signs from the dual direction): 2 m (m - 1) candidates."""
    shape = G.shape[:-2]
    m = G.shape[-1]
    Gf = G.reshape(-1, 3, m)
    n = len(Gf)
    best = np.zeros(n)
    arg = np.ones((n, m))
    if m == 0:
        return best.reshape(shape), arg.reshape(shape + (m,))
    if m == 1:
        return np.linalg.norm(Gf[:, :, 0], axis=1).reshape(shape), arg.reshape(shape + (m,))
    I, J = np.triu_indices(m, 1)
    quads = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
    scale = np.linalg.norm(Gf, axis=1)                                 # (n, m)
    per = max(1, budget // (len(I) * m * 4))
    for s in range(0, n, per):
        g = Gf[s:s + per]                                              # (b, 3, m)
        gT = np.swapaxes(g, 1, 2)                                      # (b, m, 3)
        gi, gj = gT[:, I, :], gT[:, J, :]                              # (b, p, 3)
        d0 = np.cross(gi, gj)
        gii = (gi * gi).sum(axis=-1)
        gjj = (gj * gj).sum(axis=-1)
        gij = (gi * gj).sum(axis=-1)
        den = gii * gjj - gij * gij
        good = den > 1e-24 * gii * gjj
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(good, 1.0 / den, 0.0)[..., None]
        ai = (gjj[..., None] * gi - gij[..., None] * gj) * inv
        aj = (gii[..., None] * gj - gij[..., None] * gi) * inv
        X = d0 @ g                                                     # (b, p, m): g_l . d0
        Yi = ai @ g
        Yj = aj @ g
        tol = 1e-12 * np.sqrt((d0 * d0).sum(axis=-1))[..., None] * scale[s:s + per, None, :]
        through = np.abs(X) <= tol
        sx = np.where(X >= 0.0, 1.0, -1.0)
        rows = np.arange(len(g))
        for qi, qj in quads:
            Y = qi * Yi + qj * Yj
            sg = np.where(through, np.where(Y >= 0.0, 1.0, -1.0), sx)
            v = sg @ gT                                                # (b, p, 3)
            val = np.where(good, np.sqrt((v * v).sum(axis=-1)), 0.0)
            i = val.argmax(axis=1)
            top = val[rows, i]
            up = top > best[s:s + per]
            best[s:s + per][up] = top[up]
            arg[s:s + per][up] = sg[rows, i][up]
    # all generators parallel: the zonotope is a segment
    flat = best == 0.0
    for r in np.flatnonzero(flat):
        j = int(np.argmax(scale[r]))
        sg = np.where(Gf[r].T @ Gf[r][:, j] >= 0.0, 1.0, -1.0)
        arg[r] = sg
        best[r] = float(np.linalg.norm(Gf[r] @ sg))
    return best.reshape(shape), arg.reshape(shape + (m,))


def linear(model, points, tol, *, homed: bool = False) -> Estimate:
    """First-order (Jacobian) estimate of the largest errors over the tolerance box.

    Per axis, dx_k = sum_j |de_k/dq_j| tol_j, the maximum of the linearised error over
    the box.  Overall, the maximum of |linearised e| over the box: for the raw error at
    one of the 8 vertices given by the legs' signs (the linearised error is Jp^-1 l with
    each l_i in [-sigma_i, sigma_i]); after homing (``homed``: e(P) - e(H), whose leg
    columns are no longer parallel) at the farthest vertex of the zonotope of the
    linearised errors (:func:`_zonotope_max`).  Exact as tol -> 0; no promise otherwise.
    ``model``: a Geometry (its nominal robot) or a Robot; ``tol`` (33,)."""
    ref = reference(model)
    t = check_tolerances(ref, tol)
    P = as_points(points)
    theta = ref.ik(P)
    shape = P.shape[:-1]
    Pf, thf = P.reshape(-1, 3), theta.reshape(-1, 3)
    est = np.empty((len(Pf), 4))
    if homed:
        H, thH = home_point(ref)
        SH = _nominal_sensitivity(ref, H, thH)
        active = np.flatnonzero(t > 0)
    for sl in _chunks(len(Pf), 1, budget=LINEAR_CHUNK):  # a safe point between two chunks
        interrupt.check()
        if not homed:
            Jinv, k = _nominal_factors(ref, Pf[sl], thf[sl])
            est[sl], _ = _first_order(Jinv, k, t)
            continue
        M = _nominal_sensitivity(ref, Pf[sl], thf[sl]) - SH
        est[sl, :3] = np.abs(M) @ t
        est[sl, 3], _ = _zonotope_max(M[..., active] * t[active])
    return Estimate(*(est[:, o].reshape(shape) for o in range(4)))


# --------------------------------------------------------------------------- worst case
def worst_case(model, points, tol, *, method: str = "vertex", refine: bool = True,
               interior: bool = True, homed: bool = False, backend: str = "auto") -> WorstCase:
    """Largest errors over the whole tolerance box |q_j| <= tol_j (nonlinear model), as
    found by a search: every value returned is reached by a deviation in the box (a
    lower bound of the true maximum, which :func:`deltalib.tolerance.certified` bounds
    from above).

    ``method``:

    * ``"vertex"`` (default): the errors at the 8 first-order vertices (each leg's
      parameters at the ends of their tolerances that push its effective length the same
      way; after homing, the vertices of the linearised maxima), then, with ``refine``,
      (1) an ascent over the vertices of the box: from the two best of them for each
      objective, flip the single deviation that increases the objective most, until none
      does; (2) a bounded local ascent from the best vertex of each objective that also
      moves coordinates into the interior: wherever the gradient there (the built robot's
      first-order sensitivity) points into the box along some coordinate by more than
      :data:`KKT_RTOL` of the objective (the vertex is not a local maximum of the box), a
      safeguarded coordinate-wise Newton iteration on the gradient, accepting only
      increases (:data:`ASCENT_STEPS` steps; ``interior`` False skips it).  The maximum
      over a box is not always at a vertex: where a parameter's first-order effect
      vanishes (the base angle of leg 1 on the plane y = 0) the error is even in it and its
      best value can be interior.
    * ``"enumerate"``: every vertex of the box (2^m for the m non-zero tolerances;
      m <= 20), exact among vertices.
    * ``"optimize"``: ``"vertex"`` followed by a bounded local maximisation (L-BFGS-B with
      the analytic gradient, one point at a time) over the continuous box for each
      objective; never below ``"vertex"``.

    ``homed``: the error after homing, e(P, q) - e(H, q).  ``backend``: ``"numpy"`` (the
    reference), ``"numba"`` (the evaluations in the compiled kernels of
    :mod:`deltalib.kernels.tolerance`), ``"auto"`` (numba when installed and the call is
    large, :data:`AUTO_MIN_WORK`); same results to rounding.

    Returns a :class:`WorstCase` (maxima (...,), the maximising deviations (..., 4, 33)
    and where they are interior (..., 4)).
    """
    if method not in _METHODS:
        raise DeltaError(f"method={method!r}: choose one of {', '.join(map(repr, _METHODS))}")
    ref = reference(model)
    t = check_tolerances(ref, tol)
    P0 = as_points(points)
    m_active = int(np.count_nonzero(t))
    if method == "enumerate" and m_active > 20:
        raise DeltaError(f"method='enumerate' evaluates 2^m vertices: {m_active} non-zero tolerances are "
                         "too many (at most 20); use method='vertex'")
    per_point = 2.0**m_active if method == "enumerate" else 8 + 16 * m_active
    bk = _resolve(backend, per_point * P0[..., 0].size)
    shape = P0.shape[:-1]
    prob = Problem(ref, P0.reshape(-1, 3), t, homed=homed, backend=bk)
    n, m = len(prob.P), prob.m
    best = np.zeros((n, 4))
    arg = np.zeros((n, 4, m))
    inside = np.zeros((n, 4), dtype=bool)
    if m == 0:
        return WorstCase(Estimate(*(np.zeros(shape) for _ in range(4))), np.zeros(shape + (4, N_PARAMETERS)),
                         inside.reshape(shape + (4,)))
    if method == "enumerate":
        verts = np.array(list(product((1.0, -1.0), repeat=m))) * prob.ta
        for sl in _chunks(n, 2**m):
            interrupt.check()
            vals = prob.values(sl, verts)  # (n', V, 4)
            i = vals.argmax(axis=1)
            best[sl] = np.take_along_axis(vals, i[:, None, :], axis=1)[:, 0]
            arg[sl] = verts[i]
    else:
        for sl in _chunks(n, 8 + 8 * m):
            best[sl], arg[sl] = _vertex_search(prob, sl, refine)
        if refine and interior:
            _interior_ascent(prob, best, arg, inside)
        if method == "optimize":
            for n_ in range(n):
                interrupt.check()
                for o in range(4):
                    val, u = _local_max(prob, n_, arg[n_, o], o)
                    if val > best[n_, o]:
                        best[n_, o], arg[n_, o] = val, u
                        inside[n_, o] = bool(np.any(np.abs(u) < prob.ta))
    est = Estimate(*(best[:, o].reshape(shape) for o in range(4)))
    return WorstCase(est, prob.full(arg).reshape(shape + (4, N_PARAMETERS)), inside.reshape(shape + (4,)))


def _candidates(prob: Problem, sl):
    """The 8 first-order vertices (n', 8, m) in the active columns."""
    ta, active = prob.ta, prob.active
    if not prob.homed:
        Jinv, k = _nominal_factors(prob.ref, prob.P[sl], prob.theta[sl])
        sk = np.where(k[..., LEG, KIND][..., active] >= 0.0, 1.0, -1.0)  # (n', m)
        return LEG_SIGNS[:, LEG[active]] * (sk * ta)[..., None, :]
    M = prob.first_order(sl)[..., active]                               # (n', 3, m)
    axes = np.where(M >= 0.0, 1.0, -1.0) * ta                           # (n', 3, m)
    _, z = _zonotope_max(M * ta)
    return np.concatenate([axes, -axes, (z * ta)[:, None, :], -(z * ta)[:, None, :]], axis=1)


def _vertex_search(prob: Problem, sl, refine):
    interrupt.check()
    cand = _candidates(prob, sl)                                        # (n', 8, m)
    vals = prob.values(sl, cand)                                        # (n', 8, 4)
    i = vals.argmax(axis=1)                                             # (n', 4)
    best = np.take_along_axis(vals, i[:, None, :], axis=1)[:, 0]
    arg = np.take_along_axis(cand, i[:, :, None], axis=1)               # (n', 4, m)
    if not refine:
        return best, arg
    m = prob.m
    flip = np.ones((m, m)) - 2.0 * np.eye(m)
    # ascend from the two best first-order vertices of each objective (for a per-axis
    # objective they are typically the mirror pair +e_k / -e_k, whose second-order terms
    # differ; a single-flip ascent cannot pass from one to the other)
    order = np.argsort(-vals, axis=1)                                   # (n', 8, 4)
    rows = np.arange(len(cand))
    idx = np.arange(sl.start, sl.stop)
    for o in range(4):
        for start in range(2):
            cur = cand[rows, order[:, start, o]].copy()
            val = vals[rows, order[:, start, o], o].copy()
            todo = rows.copy()
            for _ in range(m):
                interrupt.check()  # each flip evaluates m built robots per point (numpy)
                trial = cur[todo, None, :] * flip                      # (n'', m, m)
                v = prob.values(idx[todo], trial)[..., o]               # (n'', m)
                j = v.argmax(axis=1)
                gain = v[np.arange(len(todo)), j]
                up = gain > val[todo] * (1.0 + 1e-13) + 1e-300
                if not up.any():
                    break
                sel = todo[up]
                cur[sel] = trial[up, j[up]]
                val[sel] = gain[up]
                todo = sel
            better = val > best[:, o]
            arg[better, o], best[better, o] = cur[better], val[better]
    return best, arg


def _room(u, g):
    """The first-order gain per unit step that the gradient g allows coordinate u (scaled
    to [-1, 1]): inwards only at a bound, either way inside."""
    return np.where(u >= 1.0, np.maximum(-g, 0.0), np.where(u <= -1.0, np.maximum(g, 0.0), np.abs(g)))


def _interior_ascent(prob: Problem, best, arg, interior, steps: int = ASCENT_STEPS):
    """The bounded local ascent (step 2 of :func:`worst_case`), in place on ``best``
    (n, 4), ``arg`` (n, 4, m) and ``interior`` (n, 4)."""
    n, m = best.shape[0], prob.m
    ta = prob.ta
    pts, objs = np.nonzero(np.ones((n, 4), dtype=bool))
    U = arg.reshape(-1, m) / ta
    f = best.reshape(-1)
    for sl in _chunks(len(pts), m + 8, budget=1_000_000):
        interrupt.check()
        fv, G, ok = prob.gradient(pts[sl], U[sl] * ta, objs[sl])
        g = G * ta
        room = np.where(ok[:, None], _room(U[sl], g), 0.0)
        flag = (room > KKT_RTOL * np.maximum(fv, 1e-300)[:, None]).any(axis=1)
        if not flag.any():
            continue
        sel = np.arange(sl.start, sl.stop)[flag]
        u, fu, gu = U[sel].copy(), f[sel].copy(), g[flag].copy()
        curv = np.full_like(u, np.nan)
        live = np.ones(len(sel), dtype=bool)
        shrink = np.ones(len(sel))                   # halved at each rejected step
        for _ in range(steps):
            interrupt.check()
            room = _room(u, gu)
            can = room > KKT_RTOL * np.maximum(fu, 1e-300)[:, None]
            live &= can.any(axis=1)
            if not live.any():
                break
            newton = np.where(np.isfinite(curv) & (curv < 0.0), -gu / np.where(curv < 0, curv, -1.0), np.nan)
            # without a concave curvature: to the centre from a bound, else half the way to the
            # bound the gradient points at
            default = np.where(np.abs(u) >= 1.0, -u, 0.5 * (np.sign(gu) - u))
            step = np.where(can, np.where(np.isfinite(newton), newton, default), 0.0) * shrink[:, None]
            step[~live] = 0.0
            trial = np.clip(u + step, -1.0, 1.0)
            ft, Gt, okt = prob.gradient(pts[sel], trial * ta, objs[sel])
            gt = Gt * ta
            du = trial - u
            moved = (du != 0.0) & okt[:, None]
            with np.errstate(divide="ignore", invalid="ignore"):
                curv = np.where(moved, (gt - gu) / du, curv)
            up = okt & (ft > fu * (1.0 + 1e-15)) & live
            u[up], fu[up], gu[up] = trial[up], ft[up], gt[up]
            shrink = np.where(up, 1.0, 0.5 * shrink)
            live &= ~(okt & ~up & (np.abs(step) <= 1e-9).all(axis=1))
        gain = fu > f[sel]
        U[sel[gain]] = u[gain]
        f[sel[gain]] = fu[gain]
    best[...] = f.reshape(n, 4)
    arg[...] = (U * ta).reshape(n, 4, m)
    interior |= (np.abs(U) < 1.0).any(axis=1).reshape(n, 4)


def _local_max(prob: Problem, i, start, o):
    """Bounded maximisation of objective o at point i over the box, from ``start`` (m,)
    (numpy, L-BFGS-B with the analytic gradient)."""
    ta = prob.ta
    numpy_prob = prob.on("numpy")
    idx = np.array([i])
    obj = np.array([o])

    def fun(u):
        interrupt.check()  # called by L-BFGS-B's Python loop, between its steps
        f, G, ok = numpy_prob.gradient(idx, (u * ta)[None], obj)
        if not ok[0]:
            return 0.0, np.zeros_like(u)
        return -float(f[0]), -(G[0] * ta)

    res = optimize.minimize(fun, start / ta, jac=True, method="L-BFGS-B", bounds=[(-1.0, 1.0)] * prob.m,
                            options={"ftol": 1e-15, "gtol": 1e-14})
    u = np.clip(res.x, -1.0, 1.0) * ta
    return -float(fun(u / ta)[0]), u

