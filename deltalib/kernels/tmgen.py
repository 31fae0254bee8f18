"""Rigorous bounds of the stiffness indices over a box of points, and the generator of
:mod:`.boxes`, which computes them.

A reduction over a grid (the largest kappa_s and smallest eta_s of Level 1) needs only the
points that can still hold the extremum (:mod:`.pruning`).  For a box [c - h, c + h] of
points, :func:`.boxes.stiffness_boxes` computes whether every point of the box is good
(each leg reaches it, no singularity) with margins far above the rounding of
:mod:`.point`, so that the kernels give the status 0 at every point in it; an upper bound
of kappa_s and a lower bound of eta_s over the box, for the exact indices; and whether the
box is well conditioned enough for those bounds to prune (:data:`WELL_REACH`,
:data:`WELL_DET`, :data:`WELL_ETA`).

**Taylor models.**  Every quantity is carried as a second-order Taylor model in the offset
t = p - c of the point from the box's centre: f(p) in v + g.t + t^T Q t + [-r, r] for every
t with |t_k| <= h_k, a tuple of 11 floats (v, g0, g1, g2, Q00, Q11, Q22, Q01, Q02, Q12, r).
Sums and products follow the rules of Taylor-model arithmetic (the terms of degree three
and more, and the remainders, bounded into r), a power f^p by Taylor's theorem with the
Lagrange remainder over the range of f.  Each operation adds ``U`` (four units in the last
place) of its magnitude to r, so that the floating-point rounding of the model itself
(round to nearest, not directed) stays inside the bound.

**The leg in closed form.**  In leg coordinates (u radial, v tangential, w vertical, of
eq. 2.9) the elbow angle is the root of E cos theta + F sin theta = G with the smaller |theta|,
E = 2 a u, F = 2 a w, G = u^2 + v^2 + w^2 + a^2 - b^2; with rho^2 = u^2 + w^2 and
D = 4 a^2 rho^2 - G^2 (the discriminant of eq. 2.9, -h_i of eq. 2.39):

    cos theta = (u G + |w| sqrt D) / (2 a rho^2),   sin theta = (w G - sgn(w) u sqrt D) / (2 a rho^2),
    J_theta,ii = sgn(w) sqrt(D) / (2 b).

The root is a smooth function of the point wherever D > 0 and w keeps its sign (the two
roots have equal |theta| only where w = 0), which the box is checked for.

**Eigenvalues over a box.**  With the Gram matrix Gamma_ij = n_i . n_j of the distal links
(Gamma_ii = 1), K' = J_theta^-1 Gamma J_theta^-1 has the eigenvalues of K / k (eq. 3.6 as
``stiffness.py`` writes it) and C' = J_theta Gamma^-1 J_theta those of J J^T = (K / k)^-1.
A symmetric matrix affine in t has a convex largest eigenvalue and a concave smallest one,
and the ratio of the two is quasi-concave (its super-level sets are convex), so over the
box their extremes of the affine part are at the eight vertices; the quadratic part and
the remainder are a perturbation of spectral norm at most their Frobenius norm (Weyl).
So kappa_s = 1 / lambda_min(K) <= lambda_max(C') and eta_s >= min over the vertices of
(lambda_min - e) / (lambda_max + e), e that perturbation plus the error of the closed-form
eigenvalues at a vertex (:data:`EIGEN_ALLOWANCE`).

**Why the code is generated.**  The arithmetic is that of Taylor models in the three
coordinates of the point, about 150 model operations of 11 numbers each per box.  Written
as functions on tuples, numba either inlines them at its own IR level (minutes of
compilation) or leaves them as calls (no vectorisation, several times slower).  This module
therefore writes the whole computation out as straight-line scalar code, one function with
one loop over boxes.  Terms known to be zero are folded away as the code is written (the
coordinates are linear, most second-order terms of the early quantities vanish), and common
subexpressions are written once.

``python -m deltalib.kernels.tmgen`` rewrites ``boxes.py`` and its numpy twin
``boxes_np.py`` (the same operations on arrays of boxes, for the numpy reference path);
tests/test_pruning.py checks that the files are this generator's output, that the two agree, that the bounds hold at points sampled in their
boxes and that the eigenvalues' allowance covers their error.  Lengths in the caller's unit
(the drivers pass the scaled drawing).  Pure Python; imports nothing of numba.
"""

import math

#: Rounding allowance of one model operation, relative to the magnitudes it combines: four
#: units in the last place of a double.
U = 4.0 * 2.0 ** -52
_S3 = math.sqrt(3.0) / 2.0


class Code:
    """Straight-line code: scalars are Python floats (constants, folded) or variable names.

    ``numpy``: write it for arrays instead (one element per box; np.abs, np.sqrt,
    np.minimum, np.where, & in place of abs, math.sqrt, min, ... if ... else, and), the
    same arithmetic operation for operation."""

    def __init__(self, indent: str = "        ", numpy: bool = False) -> None:
        self.lines: list[str] = []
        self.memo: dict[str, str] = {}
        self.count = 0
        self.indent = indent
        self.numpy = numpy

    def let(self, expr: str) -> str:
        if expr in self.memo:
            return self.memo[expr]
        name = f"t{self.count}"
        self.count += 1
        self.lines.append(f"{self.indent}{name} = {expr}")
        self.memo[expr] = name
        return name

    def name(self, name: str, expr) -> str:
        """Bind ``name`` to ``expr`` (for readable inputs and outputs)."""
        self.lines.append(f"{self.indent}{name} = {fmt(expr)}")
        return name

    def comment(self, text: str) -> None:
        self.lines.append(f"{self.indent}# {text}")

    # arithmetic with constant folding
    def add(self, a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a + b
        if a == 0.0 and isinstance(a, float):
            return b
        if b == 0.0 and isinstance(b, float):
            return a
        return self.let(f"{fmt(a)} + {fmt(b)}")

    def sub(self, a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a - b
        if isinstance(b, float) and b == 0.0:
            return a
        if isinstance(a, float) and a == 0.0:
            return self.neg(b)
        return self.let(f"{fmt(a)} - {fmt(b)}")

    def mul(self, a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a * b
        for x, y in ((a, b), (b, a)):
            if isinstance(x, float):
                if x == 0.0:
                    return 0.0
                if x == 1.0:
                    return y
                if x == -1.0:
                    return self.neg(y)
        return self.let(f"{fmt(a)} * {fmt(b)}")

    def div(self, a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a / b
        if isinstance(a, float) and a == 0.0:
            return 0.0
        return self.let(f"{fmt(a)} / {fmt(b)}")

    def neg(self, a):
        if isinstance(a, float):
            return -a
        return self.let(f"-{fmt(a)}")

    def abs(self, a):
        if isinstance(a, float):
            return abs(a)
        return self.let(f"np.abs({a})" if self.numpy else f"abs({a})")

    def sqrt(self, a):
        if isinstance(a, float):
            return math.sqrt(a)
        return self.let(f"np.sqrt({a})" if self.numpy else f"math.sqrt({a})")

    def min(self, a, b):
        return self.let(f"np.minimum({fmt(a)}, {fmt(b)})" if self.numpy else f"min({fmt(a)}, {fmt(b)})")

    def max(self, a, b):
        return self.let(f"np.maximum({fmt(a)}, {fmt(b)})" if self.numpy else f"max({fmt(a)}, {fmt(b)})")

    def where(self, cond: str, a, b):
        if self.numpy:
            return self.let(f"np.where({cond}, {fmt(a)}, {fmt(b)})")
        return self.let(f"{fmt(a)} if {cond} else {fmt(b)}")

    def all(self, *conds: str) -> str:
        """The conjunction of boolean expressions."""
        if self.numpy:
            return self.let(" & ".join(f"({x})" for x in conds))
        return self.let(" and ".join(conds))

    def total(self, *terms):
        out = 0.0
        for t in terms:
            out = self.add(out, t)
        return out


def fmt(x) -> str:
    if isinstance(x, float):
        if math.isnan(x):
            return "math.nan"
        if math.isinf(x):
            return "math.inf" if x > 0 else "-math.inf"
        return repr(x) if x >= 0 else f"({x!r})"
    return str(x)


#: Index pairs of the six entries of the symmetric quadratic part, in the tuple's order.
PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


class TM:
    """A second-order Taylor model v + g.t + t^T Q t + [-r, r] written into ``code``."""

    def __init__(self, code: Code, v, g, Q, r) -> None:
        self.c, self.v, self.g, self.Q, self.r = code, v, tuple(g), tuple(Q), r
        self._l = self._q = self._m = None

    # the half widths and their products are variables of the generated function
    H = ("hx", "hy", "hz")
    HH = ("hxx", "hyy", "hzz", "hxy2", "hxz2", "hyz2")

    @property
    def l(self):
        """Bound of |g.t| over the box."""
        if self._l is None:
            c = self.c
            self._l = c.total(*(c.mul(c.abs(gk), h) for gk, h in zip(self.g, self.H)))
        return self._l

    @property
    def q(self):
        """Bound of |t^T Q t| over the box."""
        if self._q is None:
            c = self.c
            self._q = c.total(*(c.mul(c.abs(qk), h) for qk, h in zip(self.Q, self.HH)))
        return self._q

    @property
    def spread(self):
        """Bound of |f - v| over the box."""
        return self.c.total(self.l, self.q, self.r)

    @property
    def mag(self):
        """Bound of |f| over the box."""
        if self._m is None:
            self._m = self.c.add(self.c.abs(self.v), self.spread)
        return self._m

    def lo(self):
        return self.c.sub(self.v, self.spread)

    def hi(self):
        return self.c.add(self.v, self.spread)

    def rest(self):
        """Bound of f minus its affine part over the box."""
        return self.c.add(self.q, self.r)

    def at(self, s):
        """The affine part at t = s (three scalars)."""
        c = self.c
        return c.total(self.v, *(c.mul(gk, sk) for gk, sk in zip(self.g, s)))


def var(code: Code, centre: str, k: int) -> TM:
    return TM(code, centre, [1.0 if j == k else 0.0 for j in range(3)], [0.0] * 6, 0.0)


def lincomb(f: TM, a, g: TM | None = None, b=0.0, const=0.0) -> TM:
    """a f + b g + const (a, b, const scalars)."""
    c = f.c
    if g is None:
        g = TM(c, 0.0, [0.0] * 3, [0.0] * 6, 0.0)
        b = 0.0
    v = c.total(c.mul(a, f.v), c.mul(b, g.v), const)
    gs = [c.add(c.mul(a, x), c.mul(b, y)) for x, y in zip(f.g, g.g)]
    Qs = [c.add(c.mul(a, x), c.mul(b, y)) for x, y in zip(f.Q, g.Q)]
    r = c.total(c.mul(c.abs(a), f.r), c.mul(c.abs(b), g.r))
    scale = c.total(c.mul(c.abs(a), f.mag), c.mul(c.abs(b), g.mag), c.abs(const))
    r = c.add(r, c.mul(U, scale))
    return TM(c, v, gs, Qs, r)


def add(f: TM, g: TM) -> TM:
    return lincomb(f, 1.0, g, 1.0)


def mul(f: TM, g: TM) -> TM:
    """f g; the terms of degree three and four and all remainders go into r."""
    c = f.c
    a, b = f.v, g.v
    v = c.mul(a, b)
    gs = [c.add(c.mul(a, y), c.mul(b, x)) for x, y in zip(f.g, g.g)]
    Qs = []
    for (j, k), x, y in zip(PAIRS, f.Q, g.Q):
        cross = c.mul(f.g[j], g.g[k]) if j == k else c.mul(0.5, c.add(c.mul(f.g[j], g.g[k]), c.mul(f.g[k], g.g[j])))
        Qs.append(c.total(c.mul(a, y), c.mul(b, x), cross))
    l1, q1, e1 = f.l, f.q, f.r
    l2, q2, e2 = g.l, g.q, g.r
    r = c.total(c.mul(l1, q2), c.mul(q1, l2), c.mul(q1, q2),
                c.mul(e1, c.total(c.abs(b), l2, q2, e2)), c.mul(e2, c.total(c.abs(a), l1, q1)),
                c.mul(2.0 * U, c.mul(f.mag, g.mag)))
    return TM(c, v, gs, Qs, r)


def compose(f: TM, f0, f1, f2, m3) -> TM:
    """phi(f) from phi(v), phi'(v), phi''(v) and a bound m3 of |phi'''| over the range of f:
    phi(v + e) = phi(v) + phi'(v) e + phi''(v) e^2 / 2 + R3, |R3| <= m3 |e|^3 / 6."""
    c = f.c
    h2 = c.mul(0.5, f2)
    gs = [c.mul(f1, x) for x in f.g]
    Qs = []
    for (j, k), x in zip(PAIRS, f.Q):
        Qs.append(c.add(c.mul(f1, x), c.mul(h2, c.mul(f.g[j], f.g[k]))))
    B = f.spread
    qe = c.add(f.q, f.r)
    r = c.total(c.mul(c.abs(f1), f.r),
                c.mul(c.abs(h2), c.add(c.mul(2.0, c.mul(f.l, qe)), c.mul(qe, qe))),
                c.mul(c.div(m3, 6.0), c.mul(B, c.mul(B, B))),
                c.mul(2.0 * U, c.total(c.abs(f0), c.mul(c.abs(f1), B), c.mul(c.abs(h2), c.mul(B, B)))))
    return TM(c, f0, gs, Qs, r)


def sqrt_(f: TM):
    """(sqrt f, whether f > 0 over the box)."""
    c = f.c
    lo = f.lo()
    ok = c.let(f"{fmt(lo)} > 0.0")
    lo = c.where(ok, lo, math.nan)
    s = c.sqrt(f.v)
    return compose(f, s, c.div(0.5, s), c.div(-0.25, c.mul(s, f.v)),
                   c.div(0.375, c.mul(c.mul(lo, lo), c.sqrt(lo)))), ok


def rsqrt(f: TM):
    """(1 / sqrt f, whether f > 0 over the box)."""
    c = f.c
    lo = f.lo()
    ok = c.let(f"{fmt(lo)} > 0.0")
    lo = c.where(ok, lo, math.nan)
    s = c.div(1.0, c.sqrt(f.v))
    iv = c.div(1.0, f.v)
    return compose(f, s, c.mul(-0.5, c.mul(s, iv)), c.mul(0.75, c.mul(s, c.mul(iv, iv))),
                   c.div(1.875, c.mul(c.mul(lo, c.mul(lo, lo)), c.sqrt(lo)))), ok


def recip(f: TM):
    """(1 / f, whether f keeps away from 0 over the box)."""
    c = f.c
    lo = c.sub(c.abs(f.v), f.spread)
    ok = c.let(f"{fmt(lo)} > 0.0")
    lo = c.where(ok, lo, math.nan)
    iv = c.div(1.0, f.v)
    iv2 = c.mul(iv, iv)
    l2 = c.mul(lo, lo)
    return compose(f, iv, c.neg(iv2), c.mul(2.0, c.mul(iv2, iv)), c.div(6.0, c.mul(l2, l2))), ok


def cos_third_acos(c: Code, rr):
    """cos(acos(rr) / 3) for rr in [0, 1], as kernels.point.cos_third_acos (the same
    polynomial and Newton step)."""
    from .point import _THIRD  # numpy only at generation time

    t = c.sub(c.mul(2.0, rr), 1.0)
    f = float(_THIRD[8])
    for k in range(7, -1, -1):
        f = c.add(c.mul(f, t), float(_THIRD[k]))
    num = c.sub(c.sub(c.mul(4.0, c.mul(f, c.mul(f, f))), c.mul(3.0, f)), rr)
    den = c.sub(c.mul(12.0, c.mul(f, f)), 3.0)
    return c.sub(f, c.div(num, den))


def sym_extremes(c: Code, a11, a22, a33, a12, a13, a23):
    """(lambda_min, lambda_max, |q| + 2 p) of a symmetric 3x3 matrix by the trigonometric
    solution of its characteristic cubic, q the mean eigenvalue and p their spread, so that
    |q| + 2 p >= the spectral norm.  Accurate to :data:`EIGEN_ALLOWANCE` times that norm
    (see there: not to a few units of rounding, where two eigenvalues nearly coincide)."""
    q = c.mul(c.total(a11, a22, a33), 1.0 / 3.0)
    b11, b22, b33 = c.sub(a11, q), c.sub(a22, q), c.sub(a33, q)
    p1 = c.total(c.mul(a12, a12), c.mul(a13, a13), c.mul(a23, a23))
    p = c.sqrt(c.mul(c.total(c.mul(b11, b11), c.mul(b22, b22), c.mul(b33, b33), c.mul(2.0, p1)), 1.0 / 6.0))
    detB = c.total(c.mul(b11, c.sub(c.mul(b22, b33), c.mul(a23, a23))),
                   c.neg(c.mul(a12, c.sub(c.mul(a12, b33), c.mul(a23, a13)))),
                   c.mul(a13, c.sub(c.mul(a12, a23), c.mul(b22, a13))))
    pos = c.let(f"{p} > 0.0")
    rr = c.where(pos, c.div(detB, c.mul(2.0, c.mul(p, c.mul(p, p)))), 0.0)
    rr = c.min(c.max(rr, -1.0), 1.0)
    ca = cos_third_acos(c, c.abs(rr))
    sa = c.sqrt(c.max(c.sub(1.0, c.mul(ca, ca)), 0.0))
    neg = c.let(f"{rr} < 0.0")
    cc = c.where(neg, c.add(c.mul(0.5, ca), c.mul(_S3, sa)), ca)  # cos(pi/3 - psi) when rr < 0
    ss = c.sqrt(c.max(c.sub(1.0, c.mul(cc, cc)), 0.0))
    top = c.add(q, c.mul(c.mul(2.0, p), cc))
    bot = c.add(q, c.mul(c.mul(2.0, p), c.sub(c.mul(-0.5, cc), c.mul(_S3, ss))))
    # every eigenvalue is q + 2 p cos(.), so |q| + 2 p bounds the matrix's spectral norm
    return bot, top, c.add(c.abs(q), c.mul(2.0, p))


def frob(c: Code, e11, e22, e33, e12, e13, e23):
    return c.sqrt(c.total(c.mul(e11, e11), c.mul(e22, e22), c.mul(e33, e33),
                          c.mul(2.0, c.total(c.mul(e12, e12), c.mul(e13, e13), c.mul(e23, e23)))))


#: Error allowance of :func:`sym_extremes`, relative to |q| + 2 p.  Its eigenvalues are
#: q + 2 p cos(acos(rr) / 3 + k 2 pi / 3): rr = det(A - q I) / (2 p^3) carries an error
#: d_rr <= about 80 u |A| / p + 20 u (the diagonal of A - q I is rounded to u |A|), and
#: where two eigenvalues coincide (rr = +/-1) the eigenvalue is only Hoelder-1/2 in rr
#: (acos(1 - d) = sqrt(2 d) + ...), so the error is up to 1.1 p sqrt(d_rr)
#: <= 1.1 sqrt(100 u) |A| = 1.6e-7 |A|; sqrt(1 - c^2) for the sine adds 2 p sqrt(2 u)
#: <= 4e-8 |A|.  1e-6 is three times their sum; tests/test_pruning.py measures the error
#: on nearly degenerate matrices.
EIGEN_ALLOWANCE = 1e-6
#: The kernels' tolerances (kernels/status.py), repeated so that generation needs no import.
SINGULAR_TOL = 1e-9
#: A singularity measure counts as proved regular over a box when its lower bound is this
#: many times the kernels' tolerance.
MEASURE_FACTOR = 2.0
#: D > 0 is proved with this margin, relative to 4 a^2 rho^2 (the kernels accept D down to
#: -1e-12 of it).
REACH_MARGIN = 1e-9
#: A box is *well conditioned* (its bounds may prune it, see :mod:`.pruning`) when, besides
#: being proved good, D > WELL_REACH 4 a^2 rho^2 for each leg (the kernels' closed-form
#: root then loses at most about u / WELL_REACH of relative accuracy), det Gamma >
#: WELL_DET (|det Jp| > 1e-3) and eta_s > WELL_ETA (cond K < 1e4) over the box.
WELL_REACH = 1e-6
WELL_DET = 1e-6
WELL_ETA = 1e-4


def leg(c: Code, x: TM, y: TM, z: TM, ce: float, se: float, name: str):
    """One leg over the box (leg coordinates u, v, w; eq. 2.9 in closed form): the unit
    vector n_i (three models), J_theta,ii, 1 / J_theta,ii and the flag 'proved good'."""
    c.comment(f"leg {name}: u, v, w and the root of eq. 2.9 in closed form")
    u = lincomb(x, ce, y, se, "rR")
    v = lincomb(x, -se, y, ce)
    w = z
    rho2 = add(mul(u, u), mul(w, w))
    G = lincomb(add(rho2, mul(v, v)), 1.0, None, 0.0, "ab2")
    D = lincomb(rho2, "a4", mul(G, G), -1.0)
    pos = c.let(f"{w.v} >= 0.0")
    sg = c.where(pos, 1.0, -1.0)
    wok = c.where(pos, f"({fmt(w.lo())} > 0.0)", f"({fmt(w.hi())} < 0.0)")
    sD, ok1 = sqrt_(D)
    isD, ok2 = rsqrt(D)
    ir2, ok3 = recip(rho2)
    cnum = add(mul(u, G), lincomb(mul(w, sD), sg))
    snum = lincomb(mul(w, G), 1.0, mul(u, sD), c.neg(sg))
    cs = lincomb(mul(cnum, ir2), "i2a")
    sn = lincomb(mul(snum, ir2), "i2a")
    nu = lincomb(u, "ib", cs, "mab")
    nv = lincomb(v, "ib")
    nw = lincomb(w, "ib", sn, "mab")
    nx = lincomb(nu, ce, nv, -se)
    ny = lincomb(nu, se, nv, ce)
    d = lincomb(sD, c.mul(sg, "hib"))
    idd = lincomb(isD, c.mul(sg, "b2"))
    dmin = c.sub(c.abs(d.v), d.spread)
    okD = c.let(f"{fmt(D.lo())} > {REACH_MARGIN!r} * a4 * {fmt(rho2.v)}")
    okd = c.let(f"{fmt(dmin)} > {MEASURE_FACTOR * SINGULAR_TOL!r} * a")
    ok = c.all(ok1, ok2, ok3, wok, okD, okd)
    well = c.let(f"{fmt(D.lo())} > {WELL_REACH!r} * a4 * {fmt(rho2.v)}")
    return (nx, ny, nw), d, idd, ok, well


def dot(p, q) -> TM:
    return add(add(mul(p[0], q[0]), mul(p[1], q[1])), mul(p[2], q[2]))


def vertices():
    return [("hx" if v & 1 else "mhx", "hy" if v & 2 else "mhy", "hz" if v & 4 else "mhz") for v in range(8)]


def stiffness_body(c: Code):
    """The body of stiffness_boxes: bounds of kappa_s and eta_s over the box."""
    x, y, z = var(c, "cx", 0), var(c, "cy", 1), var(c, "cz", 2)
    n0, d0, i0, ok0, w0 = leg(c, x, y, z, 1.0, 0.0, "1")
    n1, d1, i1, ok1, w1 = leg(c, x, y, z, -0.5, _S3, "2")
    n2, d2, i2, ok2, w2 = leg(c, x, y, z, -0.5, -_S3, "3")
    c.comment("the Gram matrix of the distal links, det Gamma = det(Jp)^2")
    g01, g02, g12 = dot(n0, n1), dot(n0, n2), dot(n1, n2)
    s01, s02, s12 = mul(g01, g01), mul(g02, g02), mul(g12, g12)
    ggg = mul(mul(g01, g02), g12)
    detg = add(lincomb(s01, -1.0, s02, -1.0, 1.0), lincomb(s12, -1.0, ggg, 2.0))
    okg = c.let(f"{fmt(detg.lo())} > {(MEASURE_FACTOR * SINGULAR_TOL) ** 2!r}")
    wellg = c.let(f"{fmt(detg.lo())} > {WELL_DET!r}")
    idg, ok3 = recip(detg)
    c.comment("K' = J_theta^-1 Gamma J_theta^-1 (the eigenvalues of K / k)")
    K = (mul(i0, i0), mul(i1, i1), mul(i2, i2),
         mul(g01, mul(i0, i1)), mul(g02, mul(i0, i2)), mul(g12, mul(i1, i2)))
    c.comment("C' = J_theta adj(Gamma) J_theta / det Gamma (the eigenvalues of J J^T)")
    Cm = (mul(lincomb(s12, -1.0, None, 0.0, 1.0), mul(mul(d0, d0), idg)),
          mul(lincomb(s02, -1.0, None, 0.0, 1.0), mul(mul(d1, d1), idg)),
          mul(lincomb(s01, -1.0, None, 0.0, 1.0), mul(mul(d2, d2), idg)),
          mul(lincomb(mul(g02, g12), 1.0, g01, -1.0), mul(mul(d0, d1), idg)),
          mul(lincomb(mul(g01, g12), 1.0, g02, -1.0), mul(mul(d0, d2), idg)),
          mul(lincomb(mul(g01, g02), 1.0, g12, -1.0), mul(mul(d1, d2), idg)))
    rk = frob(c, *(t.rest() for t in K))
    rc = frob(c, *(t.rest() for t in Cm))
    c.comment("the eight vertices of the box: convex, concave and quasi-concave extremes")
    kmin, kmax, cmax, ratio = math.inf, 0.0, 0.0, math.inf
    for s in vertices():
        lo_k, hi_k, nk = sym_extremes(c, *(t.at(s) for t in K))
        _, hi_c, nc = sym_extremes(c, *(t.at(s) for t in Cm))
        ek = c.add(rk, c.mul(EIGEN_ALLOWANCE, nk))
        lo_k, hi_k = c.sub(lo_k, ek), c.add(hi_k, ek)
        kmin = lo_k if kmin == math.inf else c.min(kmin, lo_k)
        kmax = hi_k if kmax == 0.0 else c.max(kmax, hi_k)
        hc = c.add(hi_c, c.add(rc, c.mul(EIGEN_ALLOWANCE, nc)))
        cmax = hc if cmax == 0.0 else c.max(cmax, hc)
        rt = c.div(lo_k, hi_k)
        ratio = rt if ratio == math.inf else c.min(ratio, rt)
    kp = c.where(c.let(f"{kmin} > 0.0"), c.div(1.0, kmin), math.inf)
    kappa = c.min(cmax, kp)
    eta = c.max(ratio, c.div(1.0, c.mul(cmax, kmax)))
    good = c.all(ok0, ok1, ok2, okg, ok3, f"({eta} > 0.0)", f"({kappa} < math.inf)")
    well = c.all(good, w0, w1, w2, wellg, f"({eta} > {WELL_ETA!r})")
    return good, well, kappa, eta


HEADER = '''"""Bounds of the per-point indices over boxes of points: GENERATED by
:mod:`deltalib.kernels.tmgen` (``python -m deltalib.kernels.tmgen``), do not edit.

See :mod:`deltalib.kernels.tmgen` for the mathematics and why the code is written out.
"""

import math

from .jit import jit
'''

PRELUDE = """    for i in range(n):
        cx, cy, cz = CX[i], CY[i], CZ[i]
        hx, hy, hz = HX[i], HY[i], HZ[i]
        mhx, mhy, mhz = -hx, -hy, -hz
        hxx, hyy, hzz = hx * hx, hy * hy, hz * hz
        hxy2, hxz2, hyz2 = 2.0 * hx * hy, 2.0 * hx * hz, 2.0 * hy * hz
"""


def stiffness_source() -> str:
    c = Code()
    good, well, kappa, eta = stiffness_body(c)
    body = "\n".join(c.lines)
    return (f"\n\n@jit\ndef stiffness_boxes(CX, CY, CZ, HX, HY, HZ, n, a, b, R, r, GOOD, KAPPA, ETA):\n"
            f'    """For each box i (centre C*[i], half widths H*[i]): GOOD[i] = 1.0 when every point\n'
            f"    of the box is proved reachable and regular, and then kappa_s <= KAPPA[i] and\n"
            f"    eta_s >= ETA[i] over the box (k = 1, exact arithmetic); 2.0 when it is moreover\n"
            f"    well conditioned (tmgen.WELL_REACH, WELL_DET, WELL_ETA), so that the bounds may\n"
            f'    prune it; else 0.0.  {c.count} scalar temporaries."""\n'
            f"    rR = r - R\n    ab2 = a * a - b * b\n    a4 = 4.0 * a * a\n    i2a = 1.0 / (2.0 * a)\n"
            f"    ib = 1.0 / b\n    mab = -a / b\n    hib = 0.5 / b\n    b2 = 2.0 * b\n"
            f"{PRELUDE}{body}\n"
            f"        GOOD[i] = 2.0 if {well} else (1.0 if {good} else 0.0)\n"
            f"        KAPPA[i] = {fmt(kappa)}\n"
            f"        ETA[i] = {fmt(eta)}\n")


NUMPY_HEADER = '''"""Bounds of the per-point indices over boxes of points, for numpy arrays: GENERATED by
:mod:`deltalib.kernels.tmgen` (``python -m deltalib.kernels.tmgen``), do not edit.

The arithmetic of :func:`deltalib.kernels.boxes.stiffness_boxes`, operation for operation,
on arrays of boxes (the numpy reference path's pruning; imports numpy only).  See
:mod:`deltalib.kernels.tmgen` for the mathematics.
"""

import math

import numpy as np
'''


def numpy_source() -> str:
    c = Code(indent="    ", numpy=True)
    good, well, kappa, eta = stiffness_body(c)
    body = "\n".join(c.lines)
    return (f"\n\ndef stiffness_boxes(cx, cy, cz, hx, hy, hz, a, b, R, r):\n"
            f'    """(GOOD, KAPPA, ETA) of :func:`deltalib.kernels.boxes.stiffness_boxes` for the boxes of\n'
            f"    centres (cx, cy, cz) and half widths (hx, hy, hz), 1-D float64 arrays; lengths\n"
            f'    floats.  {c.count} array temporaries."""\n'
            f"    rR = r - R\n    ab2 = a * a - b * b\n    a4 = 4.0 * a * a\n    i2a = 1.0 / (2.0 * a)\n"
            f"    ib = 1.0 / b\n    mab = -a / b\n    hib = 0.5 / b\n    b2 = 2.0 * b\n"
            f"    mhx, mhy, mhz = -hx, -hy, -hz\n"
            f"    hxx, hyy, hzz = hx * hx, hy * hy, hz * hz\n"
            f"    hxy2, hxz2, hyz2 = 2.0 * hx * hy, 2.0 * hx * hz, 2.0 * hy * hz\n"
            f"    with np.errstate(all='ignore'):  # a box not proved good may take a NaN\n"
            + "\n".join("    " + line for line in body.split("\n")) + "\n"
            f"    good = np.asarray({good}, bool) & np.ones(cx.shape, bool)\n"
            f"    well = np.asarray({well}, bool) & good\n"
            f"    return (np.where(well, 2.0, np.where(good, 1.0, 0.0)),\n"
            f"            np.broadcast_to({fmt(kappa)}, cx.shape).astype(float),\n"
            f"            np.broadcast_to({fmt(eta)}, cx.shape).astype(float))\n")


def source() -> str:
    """The text of boxes.py."""
    return HEADER + stiffness_source()


def source_numpy() -> str:
    """The text of boxes_np.py."""
    return NUMPY_HEADER + numpy_source()


def main() -> None:
    here = __file__[: -len("tmgen.py")]
    for name, text in (("boxes.py", source()), ("boxes_np.py", source_numpy())):
        with open(here + name, "w") as fh:
            fh.write(text)
        print(f"wrote {here + name}")


if __name__ == "__main__":
    main()
