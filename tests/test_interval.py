"""Certified containment and accuracy (deltalib.interval) against independent answers.

Known answers: the lowest point of W on the z axis, sqrt((a + b)^2 - (R - r)^2), where
every leg is stretched; Monte Carlo samples of the pavings checked with the numpy torus
functions; the geometric error model and the full input-box maximum at sampled points;
the first-order model in the limit eps -> 0.
"""

import math
import subprocess
import sys

import numpy as np
import pytest

from deltalib import Geometry, DeltaError, InputError, UnreachableError
from deltalib import accuracy, interval, kinematics, workspace

codac = interval.require_codac()  # pinned in environment/requirements.txt

G_STAR = Geometry(a=39.9863, b=79.9235, R=10.0166, r=9.9834)
# all 8 corners of the 40 x 40 x 30 box at home are inside W, a thin lens under the
# middle of its top face is not (the upper boundary of W is a dome)
FOOL = Geometry(a=19.1, b=86.3, R=14.5, r=7.3)


def _samples(boxes, n, rng):
    lo, hi = boxes[:, 0], boxes[:, 1]
    k = rng.integers(0, len(boxes), n)
    return lo[k] + rng.random((n, 3)) * (hi[k] - lo[k])


def test_interval_functions_enclose_the_float_models():
    rng = np.random.default_rng(1)
    P = G_STAR.home + rng.uniform(-15, 15, (20, 3))
    fh, fik, fJ = (interval.torus_function(G_STAR), interval.ik_function(G_STAR),
                   interval.jacobian_function(G_STAR))
    for p in P:
        with interval.codac_rounding():
            h_lb, h_ub, lb, ub = _eval_at_point(fh, fik, p)
        ref = workspace.h(G_STAR, p)
        slack = 1e-13 * np.abs(ref)  # rounding of the float model, not of the enclosure
        assert np.all(h_lb <= ref + slack) and np.all(ref - slack <= h_ub)
        th = kinematics.ik(G_STAR, p)
        assert np.all(lb[:3] <= ref + slack) and np.all(ref - slack <= ub[:3])  # -D of eq. 2.9 is h_i
        assert np.all(lb[3:] - 1e-15 <= th) and np.all(th <= ub[3:] + 1e-15)
        with interval.codac_rounding():
            Jb = fJ.eval(codac.IntervalVector([[x, x] for x in np.concatenate([p, th])]))
            mid = np.array(Jb.mid()).reshape(3, 3)
        J = kinematics.jacobian(G_STAR, p)
        # the enclosure at a pose holds the Jacobian; compare with central differences of fk
        Jfd = np.empty((3, 3))
        for j in range(3):
            dt = np.zeros(3)
            dt[j] = 1e-6
            Jfd[:, j] = (kinematics.fk(G_STAR, th + dt) - kinematics.fk(G_STAR, th - dt)) / 2e-6
        assert np.allclose(mid, J, rtol=1e-9, atol=1e-9)
        assert np.allclose(mid, Jfd, rtol=1e-6, atol=1e-6)


def _eval_at_point(fh, fik, p):
    """Enclosures of h and of the IK pose at a point, as float arrays (lb, ub) each;
    called inside codac_rounding, since codac's own calls may set its rounding mode."""
    box = codac.IntervalVector([[x, x] for x in p])
    hv, pose = fh.eval(box), fik.eval(box)
    return np.array(hv.lb()), np.array(hv.ub()), np.array(pose.lb()), np.array(pose.ub())


def test_codac_leaves_the_callers_rounding_alone():
    """Importing codac sets upward rounding process-wide; deltalib.interval undoes that
    outside interval computations (0.1 + 0.2 rounds to nearest as usual) and switches to
    codac's mode inside them."""
    import ctypes
    import ctypes.util

    get = ctypes.CDLL(ctypes.util.find_library("m")).fegetround
    assert get() == 0 and float("0.175") == 0.175 and 0.1 + 0.2 == 0.30000000000000004
    interval.certify_box(G_STAR, (10, 10, 10))
    assert get() == 0
    with interval.codac_rounding():
        assert get() != 0
    assert get() == 0


def test_box_far_inside_is_proved_inside():
    res = interval.certify_box(G_STAR, (10, 10, 10))
    assert res.verdict == "inside" and res.witness is None
    assert len(res.boundary) == 0 and len(res.outside) == 0
    assert res.volumes[0] == pytest.approx(1000.0, rel=1e-12)
    check = workspace.box_check(G_STAR, (10, 10, 10))
    assert check.corners_inside and check.box_inside


def test_paving_brackets_the_lowest_point_on_the_axis():
    g = G_STAR
    z_low = math.sqrt((g.a + g.b) ** 2 - (g.R - g.r) ** 2)  # all three legs stretched
    assert workspace.inside(g, [0.0, 0.0, z_low - 1e-9]) and not workspace.inside(g, [0.0, 0.0, z_low + 1e-9])
    res = interval.certify_box(g, (1e-3, 1e-3, 20.0), (0.0, 0.0, z_low - 5.0), tol=0.05)
    assert res.verdict == "outside"
    assert res.inner[:, 1, 2].max() <= z_low <= res.outside[:, 0, 2].min()
    assert res.outside[:, 0, 2].min() - res.inner[:, 1, 2].max() <= 0.1  # within two widths
    assert not workspace.inside(g, res.witness)


def test_paving_boxes_are_what_they_claim():
    g, size, center = G_STAR, (30.0, 30.0, 30.0), (10.0, 0.0, 105.0)
    res = interval.certify_box(g, size, center, tol=1.0)
    assert res.verdict == "outside"
    rng = np.random.default_rng(0)
    assert workspace.inside(g, _samples(res.inner, 4000, rng)).all()
    assert not workspace.inside(g, _samples(res.outside, 4000, rng)).any()
    total = float(np.prod(size))
    assert sum(res.volumes) == pytest.approx(total, rel=1e-12)
    # Monte Carlo over the whole box: the fraction outside W lies between the proved-outside
    # volume and that plus the boundary volume (5 sigma)
    pts = np.asarray(center) + (rng.random((40000, 3)) - 0.5) * np.asarray(size)
    frac = 1.0 - workspace.inside(g, pts).mean()
    sigma = math.sqrt(frac * (1 - frac) / len(pts))
    assert res.volumes[2] / total - 5 * sigma <= frac <= (res.volumes[2] + res.volumes[1]) / total + 5 * sigma


def test_eight_corners_are_fooled_but_the_certificate_is_not():
    check = workspace.box_check(FOOL, (40, 40, 30))
    assert check.corners_inside  # the thesis's test accepts the box
    res = interval.certify_box(FOOL, (40, 40, 30), tol=1.0)
    assert res.verdict == "outside"
    assert interval.proved_outside(FOOL, res.witness)
    assert np.all(res.witness >= res.lo) and np.all(res.witness <= res.hi)
    assert workspace.h(FOOL, res.witness).max() > 0.0  # the float model agrees


def test_bad_boxes_raise_clear_errors():
    with pytest.raises(InputError, match="positive"):
        interval.certify_box(G_STAR, (0.0, 10.0, 10.0))
    with pytest.raises(InputError, match="positive"):
        interval.certify_accuracy(G_STAR, (10.0, 0.0, 10.0), eps_rad=1e-3)
    with pytest.raises(InputError, match="tol"):
        interval.certify_box(G_STAR, (10, 10, 10), tol=0.0)
    with pytest.raises(UnreachableError, match="entirely outside"):
        interval.certify_box(G_STAR, (10, 10, 10), (0.0, 0.0, 500.0))
    with pytest.raises(UnreachableError, match="outside the workspace"):
        interval.certify_accuracy(G_STAR, (10, 10, 10), (0.0, 0.0, 500.0), eps_rad=1e-3)
    with pytest.raises(UnreachableError):  # crosses the boundary of W
        interval.certify_accuracy(G_STAR, (10, 10, 10), (0.0, 0.0, 118.0), eps_rad=1e-3)
    with pytest.raises(InputError, match="z"):
        interval.certify_accuracy(G_STAR, (10, 10, 10), (0.0, 0.0, 0.0), eps_rad=1e-3)
    with pytest.raises(InputError, match="targets"):
        interval.certified_eps(G_STAR, (2, 2, 2), targets=(0.1, -1.0, 0.1), eps_trial=1e-3)


@pytest.mark.parametrize("eps", [0.0, -1e-3, float("nan"), 2.0])
def test_bad_eps_raises(eps):
    with pytest.raises(DeltaError, match="eps_rad"):
        interval.certify_accuracy(G_STAR, (2, 2, 2), eps_rad=eps)


def test_certified_errors_enclose_sampled_ones():
    eps = math.radians(0.1)
    size, center = (3.0, 3.0, 3.0), G_STAR.home + np.array([8.0, -6.0, 10.0])
    cert = interval.certify_accuracy(G_STAR, size, center, eps_rad=eps, rtol=0.04)
    assert cert.converged and np.all(cert.upper <= (1 + 0.04) * cert.lower)
    pts = workspace.box_grid(size, center, 7).reshape(-1, 3)
    e = accuracy.geometric_error(G_STAR, pts, eps)
    sampled = np.array([e.dx.max(), e.dy.max(), e.dz.max()])
    assert np.all(sampled <= cert.upper)
    assert np.all(cert.lower <= cert.upper)
    # the whole input cube, not only its corners, at the worst points found
    for k in range(3):
        full = accuracy.box_maximum(G_STAR, cert.worst[k], eps)
        assert [full.dx, full.dy, full.dz][k] <= cert.upper[k]
    # every leaf bound is an upper bound for the points of that leaf
    for (lo, hi), U in zip(cert.leaves[:20], cert.leaf_upper[:20]):
        e = accuracy.geometric_error(G_STAR, workspace.box_grid(hi - lo, (lo + hi) / 2, 3).reshape(-1, 3), eps)
        assert np.all(np.array([e.dx.max(), e.dy.max(), e.dz.max()]) <= U)


def test_first_order_limit():
    eps = 1e-8  # second-order terms ~ eps^2 |d2P/dtheta2| < 1e-13
    P0 = G_STAR.home + np.array([5.0, 3.0, -4.0])
    geo = accuracy.geometric_error(G_STAR, P0, eps)
    first = accuracy.first_order_error(G_STAR, P0, eps)
    geo_v = np.array([geo.dx, geo.dy, geo.dz], float)
    first_v = np.array([first.dx, first.dy, first.dz], float)
    assert np.all(np.abs(geo_v - first_v) < 1e-12)
    cert = interval.certify_accuracy(G_STAR, (1e-4, 1e-4, 1e-4), P0, eps_rad=eps, rtol=1e-3)
    assert cert.converged
    assert np.all(first_v <= cert.upper) and np.all(geo_v <= cert.upper)
    assert np.all(cert.upper <= first_v * (1 + 2e-3))


def test_certified_eps_is_safe_and_close():
    targets = np.array([0.02, 0.02, 0.01])
    size, center = (3.0, 3.0, 3.0), G_STAR.home + np.array([-5.0, 5.0, 5.0])
    # an eps from a coarse grid, found here by bisection on the geometric model
    pts = workspace.box_grid(size, center, 4).reshape(-1, 3)

    def worst_ratio(eps):
        e = accuracy.geometric_error(G_STAR, pts, eps)
        return max(e.dx.max() / targets[0], e.dy.max() / targets[1], e.dz.max() / targets[2])

    lo, hi = 1e-6, 1e-2
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if worst_ratio(mid) <= 1.0 else (lo, mid)
    eps_grid = lo
    res = interval.certified_eps(G_STAR, size, center, targets=targets, eps_trial=eps_grid, rtol=0.01)
    assert not res.refuted
    assert res.eps_certified <= eps_grid
    assert res.eps_certified >= 0.97 * eps_grid
    # at the certified eps the targets hold at the grid, at a finer grid and over the
    # whole input box at the worst points
    assert worst_ratio(res.eps_certified) <= 1.0
    fine = workspace.box_grid(size, center, 9).reshape(-1, 3)
    e = accuracy.geometric_error(G_STAR, fine, res.eps_certified)
    assert e.dx.max() <= targets[0] and e.dy.max() <= targets[1] and e.dz.max() <= targets[2]
    # a trial eps far too large is refuted by the errors found
    big = interval.certified_eps(G_STAR, size, center, targets=targets, eps_trial=2 * eps_grid, rtol=0.05)
    assert big.refuted and big.eps_certified < eps_grid


def test_clear_error_without_codac():
    code = (
        "import sys; sys.modules['codac'] = None\n"
        "import deltalib, deltalib.interval as iv\n"
        "from deltalib import Geometry\n"
        "try:\n"
        "    iv.certify_box(Geometry(a=30, b=70, R=20, r=10), (5, 5, 5))\n"
        "except ImportError as e:\n"
        "    print('ERR', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.startswith("ERR") and "codac" in out.stdout and "pip install" in out.stdout


def test_mirror_symmetry_used_for_centred_boxes():
    # the half-box shortcut of certify_accuracy rests on this: errors at (x, -y, z) equal
    # those at (x, y, z), over the corners and over the whole input cube
    rng = np.random.default_rng(3)
    P = G_STAR.home + rng.uniform(-15, 15, (50, 3))
    Q = P * np.array([1.0, -1.0, 1.0])
    eps = math.radians(0.2)
    e1, e2 = accuracy.geometric_error(G_STAR, P, eps), accuracy.geometric_error(G_STAR, Q, eps)
    for u, v in zip(e1, e2):
        assert np.allclose(u, v, rtol=1e-9, atol=1e-12)
    b1, b2 = accuracy.box_maximum(G_STAR, P[0], eps), accuracy.box_maximum(G_STAR, Q[0], eps)
    assert np.allclose(np.array(b1, float), np.array(b2, float), rtol=1e-6)
    # and a centred box gives the same certificate as its half y >= 0 given explicitly
    size, center = (2.0, 2.0, 2.0), np.array([1.0, 0.0, G_STAR.home[2] + 5.0])
    full = interval.certify_accuracy(G_STAR, size, center, eps_rad=eps, rtol=0.05)
    half = interval.certify_accuracy(G_STAR, (2.0, 1.0, 2.0), center + [0.0, 0.5, 0.0], eps_rad=eps, rtol=0.05)
    assert np.array_equal(full.upper, half.upper)


def test_paving_figures_draw_what_the_paving_holds():
    from deltalib.book import figures

    res = interval.certify_box(FOOL, (40, 40, 30), tol=2.0)
    levels = [res.lo[2], res.lo[2] + 0.5]
    fig = figures.paving_slices(res, levels)
    assert len(fig.data) == 3 * len(levels) and len(fig.layout.sliders[0].steps) == len(levels)
    # each rectangle is 5 points and a gap; the boundary boxes cut by the first plane
    bd = res.boundary
    cut = ((bd[:, 0, 2] <= levels[0]) & (bd[:, 1, 2] >= levels[0])).sum()
    assert len(fig.data[1].x) == 6 * cut
    fig3 = figures.paving_3d(res)
    mesh = [t for t in fig3.data if t.type == "mesh3d"]
    assert sum(len(t.i) for t in mesh) == 12 * (len(res.boundary) + len(res.outside))


_FIRST_COMPILE_UNDER_INTERVALS = r"""
import numpy as np
from deltalib import Geometry, SingularityError, accuracy, interval
from deltalib.workspace import inside

g = Geometry(a=30, b=70, R=20, r=10)
# the first run of the geometric-error kernel happens inside an interval computation
interval.certify_accuracy(g, (4.0, 4.0, 4.0), eps_rad=1e-3, max_boxes=4)
d = np.array([1.0, 0.3, 0.2]) / np.linalg.norm([1.0, 0.3, 0.2])
lo, hi = 0.0, 2 * (g.a + g.b)
for _ in range(200):
    mid = 0.5 * (lo + hi)
    lo, hi = (mid, hi) if inside(g, g.home + mid * d) else (lo, mid)
try:
    accuracy.geometric_error(g, g.home + lo * d, 1e-3, backend="numba")
    print("accepted")
except SingularityError:
    print("singular")
P = g.home + np.random.default_rng(3).uniform(-8, 8, (500, 3))
a = accuracy.geometric_error(g, P, 1e-3, backend="numba")
b = accuracy.geometric_error(g, P, 1e-3, backend="numpy")
print(max(float(np.max(np.abs(x - y) / np.abs(y))) for x, y in zip(a, b)))
"""


def test_kernels_first_compiled_inside_an_interval_computation_give_the_usual_numbers(tmp_path):
    # codac rounds upward; a numba kernel compiled (and cached) under that rounding folded
    # its constants with it and, ever after, missed a pose at a singularity.  A fresh
    # cache directory makes this process compile every kernel anew.
    env = dict(__import__("os").environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", _FIRST_COMPILE_UNDER_INTERVALS], env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    verdict, rel = out.stdout.split()
    assert verdict == "singular" and float(rel) < 1e-9
