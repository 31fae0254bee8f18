"""Random cases that hold the book's JavaScript port (``book/_static/explorers/deltalib.js``)
to deltalib.

:func:`generate` draws random geometries, points, actuated angles, actuator errors,
boxes and accuracy targets, and answers each case with deltalib exactly as the command
line does (the ``cmd_*`` functions of :mod:`deltalib.cli`, so the same quantities, units
and JSON keys: lengths in the geometry's unit, angles in degrees).  A case deltalib
refuses records the refusal (``"error"``: the message), and the port must refuse it too.

Each case is a dict ``{"fn", "args", "expect" | "error", "meta"}``:

* ``fn``: one of ``ik, fk, workspace, stiffness, error, level2, builtFk, tolerance`` (the
  port's names);
* ``args``: the port's positional arguments, in order, JSON-ready
  (``ik(G, P)``, ``fk(G, theta_deg)``, ``workspace(G, box, center)``,
  ``stiffness(G, P, k)``, ``error(G, P, eps_deg)``,
  ``level2(G, box, accuracy, {center, grid, eps_deg})``,
  ``builtFk(G, theta_deg, deviation, reference)``,
  ``tolerance(G, P, tol_length, tol_angle_deg, eps_deg)``) with ``G = {a, b, R, r}``;
* ``expect``: deltalib's JSON answer, or ``error``: deltalib's message;
* ``meta``: what the agreement test needs beyond the answer (for ``workspace``, the
  largest h_i deltalib found over the box, ``worst_h``, length^4).

The manufacturing-tolerance functions have no command-line twin of the same shape (the
``tolerance`` sub-command also runs Monte Carlo and the certified bound), so they are
answered by :mod:`deltalib.tolerance` directly, in the command line's units: ``builtFk`` by
:func:`deltalib.tolerance.built_fk` (the port's short deviation of 18, a, b, R, r, phi,
theta0 per leg with its six angles in degrees, placed in the robot's 33 parameters by
:func:`deltalib.tolerance.from_classic`; ``reference`` None for the larger z),
``tolerance`` by
:func:`deltalib.tolerance.linear` and :func:`deltalib.tolerance.worst_case` with
``method="enumerate"`` (every vertex of the tolerance box: what the port computes) at one
point, as ``{"linear": {dx, dy, dz, overall}, "worst_case": {...}, "vertices": 2^m}``.
These cases are drawn from their own random stream (``seed + 1``), after the others, so
that adding them left the earlier cases as they were.

:func:`tolerances` states the agreement required of the port, and :func:`agree` applies
it; both are shared by the browser test and the unit test of this module.
"""

from __future__ import annotations

import math

import numpy as np

from .. import casestudy, cli
from .. import tolerance as _tol
from ..errors import DeltaError
from ..geometry import Geometry
from ..kinematics import fk
from ..workspace import box_check, h


__all__ = ["generate", "answer", "agree", "tolerances", "KINDS", "TOLERANCE_KINDS", "NEAR_BOUNDARY"]

#: How many cases of each kind :func:`generate` draws per 1,000 (level2 is the costly one).
KINDS = {"ik": 200, "fk": 170, "workspace": 110, "boundary": 10, "stiffness": 200, "error": 200, "level2": 40,
         "refusals": 60}
#: Cases of the manufacturing-tolerance functions per 1,000 of :data:`KINDS` (drawn after
#: them, from their own random stream), refusals included.
TOLERANCE_KINDS = {"builtFk": 120, "tolerance": 120}
#: Near-boundary band of the workspace check, as |max h_i over the box| / (a + b)^4: the
#: port refines the worst grid point of each h_i by a projected gradient ascent, deltalib by
#: L-BFGS-B; both stop within this of the local maximum, so ``box_inside`` may differ only
#: when deltalib's largest h_i is inside the band (the box touches the boundary of W).
NEAR_BOUNDARY = 1e-7


def tolerances() -> dict:
    """Relative agreement required per function (see :func:`agree`)."""
    return {"ik": 1e-9, "fk": 1e-9, "stiffness": 1e-9, "workspace": 1e-9, "error": 1e-6, "level2": 1e-6,
            "builtFk": 1e-6, "tolerance": 1e-6}


def _cli(command: str, G: dict, **options) -> dict:
    """Run one sub-command through the command line's own parser (its defaults, its
    checks) and return its JSON object.  Floats are passed as their repr, which reads
    back exactly; None options are left out."""
    argv = [command] + [x for k in ("a", "b", "R", "r") for x in (f"--{k}", repr(float(G[k])))]
    for name, value in options.items():
        if value is None:
            continue
        text = ",".join(repr(v) for v in value) if isinstance(value, (list, tuple)) else repr(value)
        argv += [f"--{name.replace('_', '-')}", text]
    args = cli.parse_args(argv)
    out, _ = args.func(args)
    return out


def answer(fn: str, args: list) -> dict:
    """deltalib's answer to one case as the command line gives it: ``{"expect": json}`` or
    ``{"error": message}`` (``meta`` added for ``workspace``)."""
    G = args[0]
    try:
        if fn == "ik":
            out = _cli("ik", G, point=args[1])
        elif fn == "fk":
            out = _cli("fk", G, theta_deg=args[1])
        elif fn == "workspace":
            out = _cli("workspace", G, box=args[1], center=args[2])
        elif fn == "stiffness":
            out = _cli("stiffness", G, point=args[1], k=args[2])
        elif fn == "error":
            out = _cli("error", G, point=args[1], eps_deg=args[2])
        elif fn == "level2":
            opts = args[3]
            out = _cli("level2", G, box=args[1], accuracy=args[2], center=opts.get("center"),
                       grid=opts["grid"], eps_deg=opts["eps_deg"])
        elif fn == "builtFk":
            out = _built_fk(G, *args[1:])
        elif fn == "tolerance":
            out = _tolerance(G, *args[1:])
        else:
            raise ValueError(f"unknown function {fn!r}")
    except (DeltaError, cli.CLIError) as exc:
        return {"error": str(exc)}
    res = {"expect": out}
    if fn == "workspace":
        g = Geometry(**G)
        chk = box_check(g, args[1], g.home if args[2] is None else args[2])
        res["meta"] = {"worst_h": float(chk.worst_h), "scale": (g.a + g.b) ** 4}
    return res


def _built_fk(G: dict, theta_deg, deviation, reference) -> dict:
    """deltalib.tolerance.built_fk in the port's units (angles in degrees)."""
    g = Geometry(**G)
    q = np.asarray(deviation, float)
    if q.shape == (len(_tol.CLASSIC),):
        q = _tol.from_classic(np.concatenate([q[:12], np.radians(q[12:])]))
    P = _tol.built_fk(g, np.radians(np.asarray(theta_deg, float)), q, reference=reference)
    return {"point": [float(v) for v in P]}


def _tolerance(G: dict, point, tol_length, tol_angle_deg, eps_deg) -> dict:
    """The linear estimate and the worst case over every vertex of the tolerance box at
    one point (deltalib.tolerance.linear, worst_case(method="enumerate"))."""
    g = Geometry(**G)
    tol = _tol.tolerance_vector(tol_length, math.radians(tol_angle_deg), math.radians(eps_deg))
    lin = _tol.linear(g, point, tol)
    wc = _tol.worst_case(g, point, tol, method="enumerate", backend="auto" if np.count_nonzero(tol) < 18 else "numba")

    def est(e):
        return {k: float(v) for k, v in e._asdict().items()}
    return {"linear": est(lin), "worst_case": est(wc.estimate), "vertices": 2 ** int(np.count_nonzero(tol))}


def _geometry(rng, valid=True) -> dict:
    while True:
        G = {"a": float(rng.uniform(5, 45)), "b": float(rng.uniform(40, 95)),
             "R": float(rng.uniform(5, 25)), "r": float(rng.uniform(2, 15))}
        ok = G["b"] > abs(G["R"] + G["a"] - G["r"])
        if ok == valid:
            return G


def _home(G) -> list:
    reach = G["R"] + G["a"] - G["r"]
    return [0.0, 0.0, math.sqrt(G["b"] ** 2 - reach**2)]


def _reachable_point(rng, G) -> list:
    """A point of W: FK of random actuated angles (retry until the legs assemble)."""
    g = Geometry(**G)
    while True:
        th = np.radians(rng.uniform(-35, 65, 3))
        P, ok = fk(g, th, invalid="nan")
        if ok:
            return [float(v) for v in P]


def _case(fn, args) -> dict:
    return {"fn": fn, "args": args, **answer(fn, args)}


def generate(n: int = 1000, seed: int = 2026) -> list[dict]:
    """At least ``n`` random cases (mixed kinds, in the proportions of :data:`KINDS`),
    reproducible from ``seed``, each answered by deltalib (see the module docstring)."""
    rng = np.random.default_rng(seed)
    scale = n / 1000.0
    count = {k: max(1, math.ceil(v * scale)) for k, v in KINDS.items()}
    cases: list[dict] = []
    for _ in range(count["ik"]):
        G = _geometry(rng)
        if rng.random() < 0.8:
            P = _reachable_point(rng, G)
        else:  # anywhere about home, often outside W
            h = _home(G)
            span = G["a"] + G["b"]
            P = [float(h[0] + rng.uniform(-span, span)), float(h[1] + rng.uniform(-span, span)),
                 float(h[2] + rng.uniform(-span, span))]
        cases.append(_case("ik", [G, P]))
    for _ in range(count["fk"]):
        G = _geometry(rng)
        lim = 60 if rng.random() < 0.85 else 170  # wide angles: some cannot assemble
        cases.append(_case("fk", [G, [float(t) for t in rng.uniform(-lim, lim, 3)]]))
    for _ in range(count["workspace"]):
        G = _geometry(rng)
        h = _home(G)
        size = [float(v) for v in rng.uniform(0.05, 0.8, 3) * G["b"]]
        center = None if rng.random() < 0.5 else [float(h[0] + rng.normal(0, 5)), float(h[1] + rng.normal(0, 5)),
                                                  float(h[2] + rng.normal(0, 5))]
        cases.append(_case("workspace", [G, size, center]))
    # boxes that touch the boundary of W: the edge scale bisected on deltalib's box_inside,
    # then the last inside and the first outside box (a pair per draw)

    for _ in range(count["boundary"]):
        G = _geometry(rng)
        g = Geometry(**G)
        shape = rng.uniform(0.3, 1.0, 3)
        lo, hi = 0.0, 2.0 * G["b"]
        for _ in range(26):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if box_check(g, mid * shape).box_inside else (lo, mid)
        if lo > 0.0:
            cases.append(_case("workspace", [G, [float(v) for v in lo * shape], None]))
        cases.append(_case("workspace", [G, [float(v) for v in hi * shape], None]))
    for _ in range(count["stiffness"]):
        G = _geometry(rng)
        k = 1.0 if rng.random() < 0.5 else float(10 ** rng.uniform(-2, 3))
        cases.append(_case("stiffness", [G, _reachable_point(rng, G), k]))
    for _ in range(count["error"]):
        G = _geometry(rng)
        eps = float(10 ** rng.uniform(-3.5, 0.5))
        cases.append(_case("error", [G, _reachable_point(rng, G), eps]))
    for _ in range(count["level2"]):
        G = _geometry(rng)
        size = [float(v) for v in rng.uniform(0.05, 0.4, 3) * G["b"]]
        grid = [int(v) for v in rng.integers(2, 7, 3)]
        targets = [float(v) for v in rng.uniform(0.02, 0.6, 3)]
        lo = float(rng.choice([0.001, 0.01]))
        hi = float(rng.choice([0.5, 1.0, 2.0]))
        opts = {"center": None, "grid": grid, "eps_deg": [lo, hi]}
        cases.append(_case("level2", [G, size, targets, opts]))
    # refusals by construction: geometries that cannot assemble, bad numbers
    for j in range(count["refusals"]):
        kind = j % 6
        G = _geometry(rng, valid=kind != 0)
        if kind == 0:
            cases.append(_case("ik", [G, [0.0, 0.0, 50.0]]))
        elif kind == 1:
            cases.append(_case("error", [G, _reachable_point(rng, G), float(rng.choice([0.0, -0.1, 90.0, 120.0]))]))
        elif kind == 2:
            cases.append(_case("stiffness", [G, _reachable_point(rng, G), float(rng.choice([0.0, -1.0]))]))
        elif kind == 3:
            cases.append(_case("workspace", [G, [10.0, -5.0, 10.0], None]))
        elif kind == 4:
            bad = dict(G, **{str(rng.choice(["a", "b", "R", "r"])): float(rng.choice([0.0, -3.0]))})
            cases.append(_case("fk", [bad, [0.0, 0.0, 0.0]]))
        else:
            opts = {"center": None, "grid": [3, 3, 3], "eps_deg": list(casestudy.EPS_INTERVAL_DEG)}
            cases.append(_case("level2", [G, [5.0, 5.0, 5.0], [0.1, -0.2, 0.1], opts]))
    cases += _tolerance_cases(np.random.default_rng(seed + 1), scale)
    return cases


def _tolerance_cases(rng, scale: float) -> list[dict]:
    """The built robot's forward kinematics and the tolerance estimates (module docstring)."""
    cases: list[dict] = []
    count = {k: max(1, math.ceil(v * scale)) for k, v in TOLERANCE_KINDS.items()}
    for j in range(count["builtFk"]):
        G = _geometry(rng)
        th = [float(t) for t in rng.uniform(-40, 70, 3)]
        size = float(rng.choice([0.01, 0.3, 3.0]))
        q = [float(v) for v in np.concatenate([rng.normal(0, size, 12), rng.normal(0, 5 * size, 6)])]
        kind = j % 10
        ref = None
        if kind in (1, 2, 3, 4):  # the side of the commanded pose, or the mirror side
            P, ok = fk(Geometry(**G), np.radians(th), invalid="nan")
            if ok:
                ref = [float(v) for v in P] if kind < 4 else [float(P[0]), float(P[1]), float(-P[2])]
        if kind == 5:  # distal links far too short: cannot assemble
            q[3:6] = [-0.6 * G["b"]] * 3
            th = [float(t) for t in rng.uniform(-170, 170, 3)]
        if kind == 6 and j % 20 == 6:  # a wrong vector
            q = q[:17]
        cases.append(_case("builtFk", [G, th, q, ref]))
    for j in range(count["tolerance"]):
        G = _geometry(rng)
        P = _reachable_point(rng, G)
        T = float(10 ** rng.uniform(-3, -0.5))
        A = float(rng.choice([0.0, 10 ** rng.uniform(-3, -0.5)]))
        eps = float(rng.choice([0.0, 10 ** rng.uniform(-3, -0.5)]))
        kind = j % 12
        if kind == 1:
            T = 0.0 if j % 24 == 1 else T
        elif kind == 2:  # often outside W
            h = _home(G)
            span = G["a"] + G["b"]
            P = [float(h[k] + rng.uniform(-span, span)) for k in range(3)]
        elif kind == 3:  # bad tolerances
            T, A, eps = [(-0.01, A, eps), (min(G.values()) * 1.01, A, eps), (T, 95.0, eps), (T, A, 90.0)][(j // 12) % 4]
        elif kind == 4:  # coarse tolerances: some built robots cannot assemble near the boundary
            T = float(rng.uniform(0.5, 0.9) * min(G.values()))
        cases.append(_case("tolerance", [G, P, T, A, eps]))
    return cases


def _rel(x, y, scale) -> float:
    return abs(float(x) - float(y)) / max(abs(float(scale)), 1e-300)


def _check_outside(case: dict, point) -> str | None:
    """The port's outside point must lie in the box and outside W (by deltalib's h_i)."""
    G, size, center = case["args"][:3]
    g = Geometry(**G)
    c = np.asarray(g.home if center is None else center, float)
    p, half = np.asarray(point, float), np.asarray(size, float) / 2
    if np.any(np.abs(p - c) > half * (1 + 1e-12) + 1e-12):
        return f"outside_point {point} is not in the box {size} about {c.tolist()}"
    if not np.max(h(g, p)) > 0.0:
        return f"outside_point {point} is inside W (max h_i = {np.max(h(g, p)):.3g})"
    return None


def agree(case: dict, got: dict) -> str | None:
    """None when the port's result ``got`` (``{"value": json}`` or ``{"error": message}``)
    agrees with deltalib's answer in ``case``; else a line saying how it does not.

    Agreement: refusals match refusals; ik and fk to 1e-9 of the largest component
    (angles, coordinates); stiffness to 1e-9 relative per index; error to 1e-6 relative
    to the overall error (dx, dy, dz and overall); level2 to 1e-6 relative per root,
    ``None`` roots in the same places, the same limiting axis, model and number of notes;
    workspace: ``corners_inside`` equal,
    ``box_inside`` equal unless deltalib's largest h_i is within :data:`NEAR_BOUNDARY`
    of zero, and ``outside_point`` given exactly when the box is not inside.
    """
    tol = tolerances()
    fn = case["fn"]
    if "error" in case:
        return None if "error" in got else f"deltalib refuses ({case['error']}) but the port answers {got.get('value')}"
    if "error" in got:
        return f"the port refuses ({got['error']}) but deltalib answers {case['expect']}"
    exp, val = case["expect"], got["value"]
    if set(val) != set(exp):
        return f"keys {sorted(val)} differ from deltalib's {sorted(exp)}"
    if fn in ("ik", "fk"):
        key = "theta_deg" if fn == "ik" else "point"
        scale = max(abs(v) for v in exp[key])
        err = max(_rel(a, b, scale) for a, b in zip(val[key], exp[key]))
        return None if err <= tol[fn] else f"{key} {val[key]} vs {exp[key]}: relative {err:.2e}"
    if fn == "stiffness":
        err = max(_rel(val[k], exp[k], exp[k]) for k in exp)
        return None if err <= tol[fn] else f"{val} vs {exp}: relative {err:.2e}"
    if fn == "error":
        err = max(_rel(val[k], exp[k], exp["overall"]) for k in exp)
        return None if err <= tol[fn] else f"{val} vs {exp}: relative {err:.2e}"
    if fn == "level2":
        if [r is None for r in val["roots_deg"]] != [r is None for r in exp["roots_deg"]]:
            return f"roots {val['roots_deg']} vs {exp['roots_deg']}"
        if (val["axis"], val["model"], len(val["notes"])) != (exp["axis"], exp["model"], len(exp["notes"])):
            return (f"axis, model, notes {val['axis']}, {val['model']}, {val['notes']} vs "
                    f"{exp['axis']}, {exp['model']}, {exp['notes']}")
        pairs = [(val["eps_d_deg"], exp["eps_d_deg"])] + [
            (a, b) for a, b in zip(val["roots_deg"], exp["roots_deg"]) if b is not None]
        err = max(_rel(a, b, b) for a, b in pairs)
        return None if err <= tol[fn] else f"{val} vs {exp}: relative {err:.2e}"
    if fn == "builtFk":
        scale = max(abs(v) for v in exp["point"])
        err = max(_rel(a, b, scale) for a, b in zip(val["point"], exp["point"]))
        return None if err <= tol[fn] else f"point {val['point']} vs {exp['point']}: relative {err:.2e}"
    if fn == "tolerance":
        if val["vertices"] != exp["vertices"]:
            return f"vertices {val['vertices']} vs {exp['vertices']}"
        errs = [_rel(val[e][k], exp[e][k], exp[e]["overall"]) for e in ("linear", "worst_case") for k in exp[e]]
        if set(val["linear"]) != set(exp["linear"]) or set(val["worst_case"]) != set(exp["worst_case"]):
            return f"estimate keys {sorted(val['linear'])}, {sorted(val['worst_case'])} differ from deltalib's"
        err = max(errs)
        return None if err <= tol[fn] else f"{val} vs {exp}: relative {err:.2e}"
    if fn == "workspace":
        if val["corners_inside"] != exp["corners_inside"]:
            return f"corners_inside {val['corners_inside']} vs {exp['corners_inside']}"
        if (val["outside_point"] is None) != bool(val["box_inside"]):
            return f"outside_point {val['outside_point']} with box_inside {val['box_inside']}"
        if val["box_inside"] != exp["box_inside"]:
            band = abs(case["meta"]["worst_h"]) / case["meta"]["scale"]
            if band > NEAR_BOUNDARY:
                return (f"box_inside {val['box_inside']} vs {exp['box_inside']} with max h_i / (a + b)^4 = "
                        f"{band:.2e}, outside the near-boundary band {NEAR_BOUNDARY:g}")
        if val["outside_point"] is not None:
            return _check_outside(case, val["outside_point"])
        return None
    return f"unknown function {fn!r}"
