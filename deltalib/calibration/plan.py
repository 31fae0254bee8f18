"""Which poses to measure: an exchange algorithm over candidates in the usable workspace.

:func:`candidates` lays a grid over a box (about ``n`` points, spaced alike in x, y and z)
and keeps the points the robot can use: reachable, the forward kinematics of the inverse
returning the point (the assembly mode of home), and the singularity measures of
:func:`deltalib.robot.singularity_measures` at least ``min_type1`` and ``min_type2``.

:func:`plan` chooses ``n`` of them that maximise an observability index of the scaled
identification Jacobian (:mod:`deltalib.calibration.identify`) on the parameters the
candidates can identify:

* ``"O1"`` (the default) is D-optimal: O1 is a power of det(J~^T J~), and the exchange is
  Fedorov's, one design point at a time: the candidate that most increases the determinant
  when it replaces that point (the ratio det(M - J_k^T J_k + J_c^T J_c) / det(M) for all
  candidates at once, by the determinant lemma: det(I + S H) with H the Gram matrix of
  [J_c; J_k] in M^-1 and S = diag(I, -I)), swapped in while a swap gains, sweep after sweep;
* ``"O2"``, ``"O3"``, ``"O4"``: the D-optimal plan, then the same exchange with the index
  itself computed for the candidates that rank best by the determinant ratio.

The start is a seeded random choice (``seed``); a plan is a local optimum of the exchange,
so another seed may give another plan of nearly the same index.  :func:`random_index`
gives, for comparison, the index of random choices from the same candidates.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .. import budget, interrupt
from .. import robot as rb
from ..errors import InputError
from ..geometry import as_points
from .identify import INDICES, RANK_RTOL, identifiability, observability, scaling_of

__all__ = ["Candidates", "candidates", "Plan", "plan", "random_index", "DEFAULT_CANDIDATES",
           "MAX_CANDIDATES", "MIN_TYPE1", "MIN_TYPE2"]

DEFAULT_CANDIDATES = 5000
#: Most candidates a plan considers (the exchange holds a few 3 x 33 blocks per candidate).
MAX_CANDIDATES = 1_000_000
#: Default singularity margins of a usable candidate (deltalib.robot.singularity_measures).
MIN_TYPE1 = 0.05
MIN_TYPE2 = 0.05
#: Candidates whose exact index is computed per design point for O2-O4.
_SCREEN = 40
#: A swap must gain at least this relative increase of the index.
_GAIN = 1e-9


class Candidates(NamedTuple):
    """Usable poses of a box: ``points`` (n, 3), commanded ``theta`` (n, 3) radians, and
    how many grid points were tried."""

    points: np.ndarray
    theta: np.ndarray
    tried: int


def _grid_counts(size, n: int) -> tuple[int, int, int]:
    """Points along x, y, z, spaced alike (at least 2 per axis), whose number is nearest
    ``n`` among the spacings tried (a geometric scan about the ideal spacing)."""
    size = np.asarray(size, float)
    h0 = (np.prod(size) / n) ** (1.0 / 3.0)
    best = None
    for h in h0 * np.geomspace(0.5, 2.0, 401):
        counts = tuple(max(2, int(round(s / h)) + 1) for s in size)
        gap = abs(math.prod(counts) - n)
        if best is None or gap < best[0]:
            best = (gap, counts)
    return best[1]


def candidates(robot: rb.Robot, box, center=None, *, n: int = DEFAULT_CANDIDATES,
               min_type1: float = MIN_TYPE1, min_type2: float = MIN_TYPE2) -> Candidates:
    """The usable grid points of the box of sides ``box`` about ``center`` (default the
    robot's home), about ``n`` of them tried (see the module)."""
    size = np.asarray(box, float)
    if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0):
        raise InputError(f"box = {box!r:.60} must be three positive lengths LX,LY,LZ")
    if not (isinstance(n, (int, np.integer)) and 1 <= n <= MAX_CANDIDATES):
        raise InputError(f"candidates = {n!r} must be an integer between 1 and {MAX_CANDIDATES:,}")
    for name, v in (("min_type1", min_type1), ("min_type2", min_type2)):
        if not (0.0 <= v < 1.0):
            raise InputError(f"{name} = {v!r} must be in [0, 1)")
    c = robot.home if center is None else as_points(center)
    counts = _grid_counts(size, int(n))
    budget.check_grid("the candidate poses of a plan", counts, 3 * 8 * (3 + 3 + 33 * 3))
    axes = [np.linspace(ci - s / 2, ci + s / 2, k) for ci, s, k in zip(c, size, counts)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    theta, ok = rb.ik(robot, P, invalid="nan", backend="numpy")
    P, theta = P[ok], theta[ok]
    back, ok2 = rb.fk(robot, theta, invalid="nan", backend="numpy")
    same = ok2 & (np.linalg.norm(np.where(ok2[:, None], back, 0.0) - P, axis=1)
                  <= 1e-9 * robot.drawing.b)
    P, theta = P[same], theta[same]
    if len(P):
        t1, t2 = rb.singularity_measures(robot, P)
        keep = (t1 >= min_type1) & (t2 >= min_type2)
        P, theta = P[keep], theta[keep]
    return Candidates(P, theta, int(np.prod(counts)))


class Plan(NamedTuple):
    """A plan: ``theta`` (n, 3) commanded angles (radians) and ``points`` (n, 3) of the
    chosen poses, ``index`` (its name) and ``value`` (the plan's index), the plan's
    ``observability`` (O1-O4), the ``rank`` the candidates can identify and the fixed
    parameters, the number of ``candidates`` and exchange ``sweeps``."""

    theta: np.ndarray
    points: np.ndarray
    index: str
    value: float
    observability: dict
    rank: int
    fixed: list
    unidentifiable: list
    candidates: int
    sweeps: int
    z_only: bool


def _blocks(robot, theta, cols, z_only):
    scaling = scaling_of(robot)
    S = rb.pose_sensitivity(robot, theta)
    if z_only:
        S = S[:, 2:3, :]
    return S[:, :, cols] * scaling.factors[cols] / scaling.length


def _index(M_eig, name, n_poses):
    s = np.sqrt(np.clip(M_eig, 0.0, None))
    s = np.sort(s, axis=-1)[..., ::-1]
    if name == "O1":
        return np.exp(np.mean(np.log(np.maximum(s, 1e-300)), axis=-1)) / math.sqrt(n_poses)
    if name == "O2":
        return s[..., -1] / s[..., 0]
    if name == "O3":
        return s[..., -1]
    return s[..., -1] ** 2 / s[..., 0]


def _det(A):
    """Determinants of a stack of 1 x 1 or 3 x 3 matrices (..., d, d), closed form."""
    if A.shape[-1] == 1:
        return A[..., 0, 0]
    return (A[..., 0, 0] * (A[..., 1, 1] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 1])
            - A[..., 0, 1] * (A[..., 1, 0] * A[..., 2, 2] - A[..., 1, 2] * A[..., 2, 0])
            + A[..., 0, 2] * (A[..., 1, 0] * A[..., 2, 1] - A[..., 1, 1] * A[..., 2, 0]))


def _exchange_d(B, design, max_sweeps):
    """Fedorov's exchange for D-optimality over candidate blocks B (C, d, p).

    For the design point k and a candidate c, with G = J M^-1 J^T of the pair, the ratio
    det(M - J_k^T J_k + J_c^T J_c) / det(M) = det(I + S H) (module) is computed by the
    Schur complement of its candidate block: det(A) det(I - G_kk + G_kc A^-1 G_ck),
    A = I + G_cc; A depends on M alone and is kept until a swap changes M."""
    C, d, p = B.shape
    Bt = np.ascontiguousarray(np.transpose(B, (0, 2, 1)))    # (C, p, d)
    Bf = B.reshape(C * d, p)
    M = np.einsum("kdi,kdj->ij", B[design], B[design])
    ridge = 1e-12 * np.trace(M) / p
    in_design = np.zeros(C, dtype=bool)
    in_design[design] = True
    eye = np.eye(d)
    sweeps = 0
    stale = True
    for sweeps in range(1, max_sweeps + 1):
        swapped = False
        for pos in range(len(design)):
            interrupt.check()  # a safe point at each exchange step (numpy over C candidates)
            if stale:
                Minv = np.linalg.inv(M + ridge * np.eye(p))
                BM = (Bf @ Minv).reshape(C, d, p)              # (C, d, p)
                A = eye + np.matmul(BM, Bt)                     # I + G_cc, (C, d, d)
                detA = _det(A)
                Ainv = np.linalg.inv(A)
                stale = False
            k = design[pos]
            Gck = BM @ B[k].T                                   # (C, d, d)
            Gkk = B[k] @ Minv @ B[k].T
            Sc = (eye - Gkk) + np.matmul(np.transpose(Gck, (0, 2, 1)), np.matmul(Ainv, Gck))
            ratio = detA * _det(Sc)
            ratio[in_design] = -np.inf
            c = int(np.argmax(ratio))
            if ratio[c] > 1.0 + _GAIN:
                M = M - B[k].T @ B[k] + B[c].T @ B[c]
                in_design[k], in_design[c] = False, True
                design[pos] = c
                swapped = True
                stale = True
        if not swapped:
            break
    return design, sweeps


def _exchange_index(B, design, name, max_sweeps):
    """The exchange for O2-O4: per design point, the candidates best by the determinant
    ratio, then the index itself."""
    C, d, p = B.shape
    Bt = np.ascontiguousarray(np.transpose(B, (0, 2, 1)))
    Bf = B.reshape(C * d, p)
    n = len(design)
    in_design = np.zeros(C, dtype=bool)
    in_design[design] = True
    M = np.einsum("kdi,kdj->ij", B[design], B[design])
    best = float(_index(np.linalg.eigvalsh(M), name, n))
    sweeps = 0
    for sweeps in range(1, max_sweeps + 1):
        swapped = False
        for pos in range(n):
            interrupt.check()
            k = design[pos]
            base = M - B[k].T @ B[k]
            try:
                Binv = np.linalg.inv(base + 1e-12 * np.trace(M) / p * np.eye(p))
            except np.linalg.LinAlgError:
                continue
            gain = np.linalg.det(np.eye(d) + np.matmul((Bf @ Binv).reshape(C, d, p), Bt))
            gain[in_design] = -np.inf
            top = np.argsort(-gain)[:_SCREEN]
            trial = base + np.matmul(Bt[top], B[top])
            vals = _index(np.linalg.eigvalsh(trial), name, n)
            j = int(np.argmax(vals))
            if vals[j] > best * (1.0 + _GAIN):
                c = int(top[j])
                M = trial[j]
                best = float(vals[j])
                in_design[k], in_design[c] = False, True
                design[pos] = c
                swapped = True
        if not swapped:
            break
    return design, sweeps


def plan(robot: rb.Robot, n: int, box, center=None, *, index: str = "O1", seed=0,
         z_only: bool = False, n_candidates: int = DEFAULT_CANDIDATES,
         min_type1: float = MIN_TYPE1, min_type2: float = MIN_TYPE2, max_sweeps: int = 50,
         cands: Candidates | None = None, progress=None) -> Plan:
    """``n`` poses of the box maximising ``index`` (see the module); ``z_only`` plans
    for an instrument that measures z alone; ``progress(stage, i, n)`` is told when the
    exchange ends."""
    if index not in INDICES:
        raise InputError(f"index = {index!r}: choose one of {', '.join(INDICES)}")
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise InputError(f"the number of poses to plan must be a positive integer, got {n!r}")
    cands = candidates(robot, box, center, n=n_candidates, min_type1=min_type1,
                       min_type2=min_type2) if cands is None else cands
    C = len(cands.points)
    if C < n:
        raise InputError(f"only {C} usable candidate poses in the box (of {cands.tried} tried), fewer "
                         f"than the {n} to plan: a larger box, more candidates or smaller margins")
    d = 1 if z_only else 3
    Sfull = rb.pose_sensitivity(robot, cands.theta)
    J = (Sfull[:, 2:3, :] if z_only else Sfull).reshape(-1, rb.N_PARAMETERS)
    ident = identifiability(robot, jacobian=J, n_poses=C, rtol=RANK_RTOL)
    cols = np.flatnonzero(ident.identified)
    if n * d <= ident.rank:
        need = ident.rank // d + 1
        raise InputError(f"{n} poses measure {n * d} coordinates, not more than the {ident.rank} "
                         f"parameter combinations the candidates identify: plan at least {need} poses")
    scaling = scaling_of(robot)
    B = (Sfull[:, 2:3, :] if z_only else Sfull)[:, :, cols] * scaling.factors[cols] / scaling.length
    rng = np.random.default_rng(seed)
    design = rng.choice(C, size=n, replace=False)
    design, sweeps = _exchange_d(B, design, max_sweeps)
    if index != "O1":
        design, more = _exchange_index(B, design, index, max_sweeps)
        sweeps += more
    if progress is not None:
        progress("plan exchange sweep", sweeps, sweeps)
    design = np.sort(design)
    obs = observability(B[design].reshape(-1, len(cols)), n)
    return Plan(cands.theta[design], cands.points[design], index, obs[index], obs, ident.rank,
                ident.fixed, ident.unidentifiable, C, sweeps, z_only)


def random_index(robot: rb.Robot, cands: Candidates, n: int, plan_: Plan, *, seed=0,
                 repeats: int = 20) -> np.ndarray:
    """The index of ``repeats`` random choices of ``n`` poses among ``cands``, on the
    columns ``plan_`` identifies (for comparison with the plan)."""
    ident_cols = np.array([j for j, name in enumerate(rb.NAMES) if name not in plan_.fixed])
    B = _blocks(robot, cands.theta, ident_cols, plan_.z_only)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(repeats):
        interrupt.check()
        pick = rng.choice(len(cands.points), size=n, replace=False)
        out.append(observability(B[pick].reshape(-1, len(ident_cols)), n)[plan_.index])
    return np.array(out)
