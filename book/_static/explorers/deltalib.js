/* deltalib.js: the core computations of deltalib, ported to the browser for the book's
 * live explorers.  A classic script (no module loader, so that it also runs from file://)
 * that sets window.deltalib.  The Python library is the reference; this port covers only
 * what the explorers need, and tests/browser/test_explorers.py holds the two together on
 * random cases exported by deltalib.book.port_cases.
 *
 * Public functions take and return the quantities, units and JSON keys of the command line
 * (`python -m deltalib ... --json`): lengths in the geometry's unit, angles in degrees,
 * G = {a, b, R, r}.
 *
 *   ik(G, P)                -> {theta_deg: [t1, t2, t3]}        (eqs. 2.5-2.11)
 *   fk(G, theta_deg)        -> {point: [x, y, z]}               (eqs. 2.19-2.22)
 *   workspace(G, box, center) -> {corners_inside, box_inside, outside_point}
 *   stiffness(G, P, k = 1)  -> {stiffness_index, condition_index}  (section 3.2)
 *   error(G, P, eps_deg)    -> {dx, dy, dz, overall}            (Algorithm 1)
 *   level2(G, box, accuracy, {center, grid, eps_deg}) -> {eps_d_deg, roots_deg, axis, notes, model}
 *   builtFk(G, theta_deg, deviation, reference) -> {point}      (deltalib.tolerance.built_fk)
 *   tolerance(G, P, tol_length, tol_angle_deg, eps_deg) -> {linear, worst_case, vertices}
 *   klipperConfig(text)     -> {robot, machine}  (deltalib import --format klipper --json)
 *   klipperFk(text, theta_deg), klipperIk(text, point), klipperError(text, point, steps)
 *                           -> deltalib fk / ik / error --robot FILE of the imported robot,
 *                              in Klipper's frame (mm above the bed, arm angles positive up)
 *
 * builtFk: the robot built with per-leg a_i, b_i, R_i, r_i and base joints rotated by
 * dphi_i (deltalib.tolerance): deviation is q of deltalib.tolerance.PARAMETERS (18 values,
 * da_1..3, db_1..3, dR_1..3, dr_1..3 in the length unit, then dphi_1..3 and dtheta_1..3 in
 * degrees); reference: a point on the side of the plane of the sphere centres wanted
 * (default null: the larger z).  tolerance: at the point P, the largest |e_x|, |e_y|,
 * |e_z|, |e| of e = FK_built(IK(P) + dtheta) - P over the tolerance box (T on the twelve
 * lengths, A on the three base-joint angles, eps on the actuators): linear is
 * deltalib.tolerance.linear; worst_case is the maximum over every vertex of the box, as
 * deltalib.tolerance.worst_case(method="enumerate") (2^m built robots for m non-zero
 * tolerances, 262,144 when all three are set; each leg's 2^(m/3) centres are computed once).
 *
 * Bad input throws an Error whose message names the problem and the value.
 *
 * workspace: corners_inside is the thesis's eight-corner test (eq. 2.41), exactly as in
 * deltalib.  box_inside is, here, the largest h_i over a 21 x 21 x 21 grid of the box (the
 * grid deltalib searches) refined by a projected gradient ascent of each h_i from its
 * worst grid point; deltalib refines with scipy's L-BFGS-B instead.  The two find the same
 * local maxima to the optimisers' tolerances, so they can disagree only when the largest
 * h_i over the box is within that tolerance of zero (the box touches the boundary of W).
 *
 * level2: scipy's brentq (scipy/optimize/Zeros/brentq.c, by Charles Harris) step for
 * step, with deltalib's xtol = 1e-12 rad and rtol = 4 * machine epsilon, so the roots agree.
 */
(function (root) {
  "use strict";

  var SQ3 = Math.sqrt(3.0) / 2.0;
  // outward unit vectors e_i of the legs at phi_i = 0, 120, 240 degrees (exact halves)
  var COS = [1.0, -0.5, -0.5];
  var SIN = [0.0, SQ3, -SQ3];
  var SINGULAR_TOL = 1e-9;
  var DEG = Math.PI / 180.0;    // numpy's deg2rad factor
  var RAD = 180.0 / Math.PI;    // numpy's rad2deg factor
  var EPS = 2.220446049250313e-16;
  // sign patterns of the eight corners of the input box (itertools.product((1, -1), repeat=3))
  var CORNERS = [[1, 1, 1], [1, 1, -1], [1, -1, 1], [1, -1, -1],
                 [-1, 1, 1], [-1, 1, -1], [-1, -1, 1], [-1, -1, -1]];
  var GRID = [80, 80, 40];          // the thesis's grid of W_P (deltalib.casestudy.GRID)
  var EPS_INTERVAL_DEG = [0.001, 0.5];

  // --- formatting and checks ---------------------------------------------------------
  function g6(v) {            // Python's format(v, ".6g"), near enough for messages
    if (!isFinite(v)) { return String(v); }
    var s = Number(v).toPrecision(6);
    if (s.indexOf("e") >= 0) {
      var m = s.split("e");
      var mant = m[0].indexOf(".") >= 0 ? m[0].replace(/0+$/, "").replace(/\.$/, "") : m[0];
      var ex = parseInt(m[1], 10);
      return mant + "e" + (ex < 0 ? "-" : "+") + (Math.abs(ex) < 10 ? "0" : "") + Math.abs(ex);
    }
    return s.indexOf(".") >= 0 ? s.replace(/0+$/, "").replace(/\.$/, "") : s;
  }
  function list(v) { return "[" + v.map(function (x) { return String(x); }).join(", ") + "]"; }
  function fail(kind, message) {
    var e = new Error(message);
    e.name = kind;
    throw e;
  }
  function isNum(v) { return typeof v === "number" && !isNaN(v); }

  function geometry(G) {
    if (G === null || typeof G !== "object") { fail("GeometryError", "geometry must be an object {a, b, R, r}; got " + G); }
    var out = {};
    ["a", "b", "R", "r"].forEach(function (name) {
      var v = G[name];
      if (typeof v === "string" && v.trim() !== "") { v = Number(v); }
      if (!isNum(v)) { fail("GeometryError", "geometry field " + name + "=" + JSON.stringify(G[name]) + " is not a number"); }
      if (!isFinite(v)) { fail("GeometryError", "geometry field " + name + "=" + v + " is not finite"); }
      if (v <= 0) { fail("GeometryError", "geometry field " + name + "=" + v + " must be positive"); }
      out[name] = v;
    });
    var reach = out.R + out.a - out.r;
    if (out.b <= Math.abs(reach)) {
      fail("GeometryError", "geometry a=" + g6(out.a) + ", b=" + g6(out.b) + ", R=" + g6(out.R) + ", r=" + g6(out.r) +
           " cannot assemble at theta = 0: need b > |R + a - r| = " + g6(Math.abs(reach)));
    }
    out.name = "Geometry(a=" + out.a + ", b=" + out.b + ", R=" + out.R + ", r=" + out.r + ")";
    return out;
  }
  function home(g) { var reach = g.R + g.a - g.r; return [0.0, 0.0, Math.sqrt(g.b * g.b - reach * reach)]; }

  function triple(v, name, what) {
    if (!Array.isArray(v) && !(v && typeof v.length === "number")) { fail("InputError", name + " must be three numbers (" + what + "); got " + JSON.stringify(v)); }
    if (v.length !== 3) { fail("InputError", name + " must be three numbers (" + what + "); got " + v.length + " values"); }
    var out = [];
    for (var i = 0; i < 3; i++) {
      var x = v[i];
      if (typeof x === "string" && x.trim() !== "") { x = Number(x); }
      if (typeof x !== "number") { fail("InputError", name + " must be three numbers (" + what + "); got " + JSON.stringify(v)); }
      out.push(x);
    }
    if (!out.every(isFinite)) { fail("InputError", name + " contains NaN or inf: " + list(out)); }
    return out;
  }
  function positiveTriple(v, name, what) {
    var t = triple(v, name, what);
    if (Math.min.apply(null, t) <= 0) { fail("InputError", name + " must be positive and finite; got " + list(t)); }
    return t;
  }

  // --- inverse kinematics (eqs. 2.5-2.11) --------------------------------------------
  // Leg coordinates (u_i, v_i, w_i) of C_i relative to A_i (eq. 2.1), then the half-angle
  // quadratic (G + E) t^2 - 2 F t + (G - E) = 0 (eq. 2.9), the root with the smaller |t|.
  // out: theta (rad) per leg into th[0..2]; returns 0 when reachable, else the leg
  // (1..3) that cannot reach it, with its discriminant D in dOut[0].
  function ikRad(g, x, y, z, th, dOut) {
    var a = g.a, b = g.b, off = g.r - g.R, ab = a * a - b * b;
    for (var i = 0; i < 3; i++) {
      var c = COS[i], s = SIN[i];
      var u = x * c + y * s + off, v = -x * s + y * c, w = z;
      var Gq = u * u + v * v + w * w + ab;
      var Ec = 2.0 * a * u, Fc = 2.0 * a * w;
      var D = Ec * Ec + Fc * Fc - Gq * Gq;
      var scale = Ec * Ec + Fc * Fc;
      var sqrtD = Math.sqrt(D > 0.0 ? D : 0.0);
      var q = Fc + (Fc >= 0.0 ? sqrtD : -sqrtD);
      var ta = q / (Gq + Ec);
      if (isNaN(ta)) { ta = Infinity; }
      var tb = q === 0.0 ? Fc / (Gq + Ec) : (Gq - Ec) / q;
      var t = Math.abs(ta) < Math.abs(tb) ? ta : tb;
      var ok = D >= -1e-12 * Math.max(scale, 1e-300) && isFinite(t);
      if (!ok) { if (dOut) { dOut[0] = D; } return i + 1; }
      th[i] = 2.0 * Math.atan(t);
    }
    return 0;
  }

  function ikChecked(g, P) {
    var th = [0, 0, 0], D = [0];
    var leg = ikRad(g, P[0], P[1], P[2], th, D);
    if (leg) {
      fail("UnreachableError", "point " + list(P) + " is outside the workspace of " + g.name +
           ": leg " + leg + " cannot reach it (h_" + leg + " = " + g6(-D[0]) + " > 0)");
    }
    return th;
  }

  // --- forward kinematics (eqs. 2.19-2.22) -------------------------------------------
  // Sphere centres S_i = B_i - r e_i; P = S_1 + Q + step d with d = (S_2 - S_1) x (S_3 - S_1),
  // the larger-z intersection.  Writes P into out[0..2] and the centres' plane normal d
  // and S_1 into aux (if given); returns 0, 1 (collinear centres) or 2 (spheres do not meet,
  // with b's shortfall in aux.short).
  function fkRad(g, t0, t1, t2, out, aux) {
    var a = g.a, rad = g.R - g.r, b = g.b;
    var r0 = rad + a * Math.cos(t0), r1 = rad + a * Math.cos(t1), r2 = rad + a * Math.cos(t2);
    var s0x = r0 * COS[0], s0y = r0 * SIN[0], s0z = a * Math.sin(t0);
    var s1x = r1 * COS[1], s1y = r1 * SIN[1], s1z = a * Math.sin(t1);
    var s2x = r2 * COS[2], s2y = r2 * SIN[2], s2z = a * Math.sin(t2);
    var n2x = s1x - s0x, n2y = s1y - s0y, n2z = s1z - s0z;
    var n3x = s2x - s0x, n3y = s2y - s0y, n3z = s2z - s0z;
    var dx = n2y * n3z - n2z * n3y, dy = n2z * n3x - n2x * n3z, dz = n2x * n3y - n2y * n3x;
    var dd = dx * dx + dy * dy + dz * dz;
    var h22 = 0.5 * (n2x * n2x + n2y * n2y + n2z * n2z);
    var h33 = 0.5 * (n3x * n3x + n3y * n3y + n3z * n3z);
    // n3 x d and d x n2
    var c1x = n3y * dz - n3z * dy, c1y = n3z * dx - n3x * dz, c1z = n3x * dy - n3y * dx;
    var c2x = dy * n2z - dz * n2y, c2y = dz * n2x - dx * n2z, c2z = dx * n2y - dy * n2x;
    var qx = (h22 * c1x + h33 * c2x) / dd, qy = (h22 * c1y + h33 * c2y) / dd, qz = (h22 * c1z + h33 * c2z) / dd;
    var h2 = (b * b - (qx * qx + qy * qy + qz * qz)) / dd;
    if (!(dd > 1e-24 * a * a * a * a)) { return 1; }
    if (!(h2 >= 0.0)) { if (aux) { aux.short = Math.sqrt(-h2 * dd); } return 2; }
    var step = (dz >= 0.0 ? 1.0 : -1.0) * Math.sqrt(h2);
    out[0] = s0x + qx + step * dx;
    out[1] = s0y + qy + step * dy;
    out[2] = s0z + qz + step * dz;
    if (aux) { aux.dx = dx; aux.dy = dy; aux.dz = dz; aux.sx = s0x; aux.sy = s0y; aux.sz = s0z; }
    return 0;
  }

  function degList(th) {
    // degrees as typed: 12 significant digits undo the deg -> rad -> deg rounding
    return list(th.map(function (t) { return Number((t * RAD).toPrecision(12)); }));
  }

  // --- Jacobian factors with the singularity checks (deltalib.kinematics.checked_factors)
  // n: the rows n_i of Jp (unit distal-link vectors), dth: diagonal of J_theta, det Jp.
  function factors(g, x, y, z, th, n, dth) {
    var a = g.a, off = g.r - g.R;
    for (var i = 0; i < 3; i++) {
      var c1 = Math.cos(th[i]), s1 = Math.sin(th[i]);
      var radial = off - a * c1;
      var nx = (x + radial * COS[i]) / g.b, ny = (y + radial * SIN[i]) / g.b, nz = (z - a * s1) / g.b;
      n[3 * i] = nx; n[3 * i + 1] = ny; n[3 * i + 2] = nz;
      var ne = nx * COS[i] + ny * SIN[i];
      dth[i] = a * (-s1 * ne + c1 * nz);
    }
    return n[0] * (n[4] * n[8] - n[5] * n[7]) + n[1] * (n[5] * n[6] - n[3] * n[8]) + n[2] * (n[3] * n[7] - n[4] * n[6]);
  }
  // 0: regular; 1: type I; 2: type II singularity (measures into m[0], m[1])
  function singular(g, det, dth, m) {
    var t1 = Math.min(Math.abs(dth[0]), Math.abs(dth[1]), Math.abs(dth[2])) / g.a, t2 = Math.abs(det);
    if (m) { m[0] = t1; m[1] = t2; }
    if (!(t1 > SINGULAR_TOL)) { return 1; }
    if (!(t2 > SINGULAR_TOL)) { return 2; }
    return 0;
  }
  function checkRegular(g, P, th, n, dth) {
    var det = factors(g, P[0], P[1], P[2], th, n, dth), m = [0, 0];
    var kind = singular(g, det, dth, m);
    if (kind) {
      var what = kind === 1 ? "type I (a leg stretched or folded, or a distal link along its motor axis)" : "type II (distal links parallel to one plane)";
      fail("SingularityError", "point " + list(P) + " is at a " + what + " singularity of " + g.name +
           " (measure " + Number(m[kind - 1]).toPrecision(3) + " <= " + SINGULAR_TOL + ")");
    }
    return det;
  }

  // --- eigenvalues of a symmetric 3x3 matrix in closed form (deltalib.stiffness.sym3_eigvalsh)
  function cross(u, v) { return [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]; }
  function dot(u, v) { return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]; }
  function sym3(A, det, out) {
    var a11 = A[0], a22 = A[4], a33 = A[8], a12 = A[1], a13 = A[2], a23 = A[5];
    var q = (a11 + a22 + a33) / 3.0;
    var p1 = a12 * a12 + a13 * a13 + a23 * a23;
    var b11 = a11 - q, b22 = a22 - q, b33 = a33 - q;
    var p = Math.sqrt((b11 * b11 + b22 * b22 + b33 * b33 + 2.0 * p1) / 6.0);
    var detB = (b11 * (b22 * b33 - a23 * a23) - a12 * (a12 * b33 - a23 * a13) + a13 * (a12 * a23 - b22 * a13));
    var rr = p > 0.0 ? detB / (2.0 * p * p * p) : 0.0;
    if (isNaN(rr)) { rr = 0.0; }
    var phi = Math.acos(Math.min(Math.max(rr, -1.0), 1.0)) / 3.0;
    var top = phi <= Math.PI / 6.0;
    var lone = q + 2.0 * p * (top ? Math.cos(phi) : Math.cos(phi + 2.0 * Math.PI / 3.0));
    var M0 = [A[0] - lone, A[1], A[2]], M1 = [A[3], A[4] - lone, A[5]], M2 = [A[6], A[7], A[8] - lone];
    var c = [cross(M1, M2), cross(M2, M0), cross(M0, M1)];
    var best = 0, bn = dot(c[0], c[0]);
    for (var j = 1; j < 3; j++) { var cn = dot(c[j], c[j]); if (cn > bn) { bn = cn; best = j; } }
    var v = c[best], vn = Math.sqrt(dot(v, v));
    if (!(vn > 0.0)) { v = [0.0, 0.0, 1.0]; } else { v = [v[0] / vn, v[1] / vn, v[2] / vn]; }
    var av = [Math.abs(v[0]), Math.abs(v[1]), Math.abs(v[2])];
    var k = 0;
    if (av[1] < av[k]) { k = 1; }
    if (av[2] < av[k]) { k = 2; }
    var axis = [0, 0, 0]; axis[k] = 1.0;
    var u1 = cross(v, axis), u1n = Math.sqrt(dot(u1, u1));
    u1 = [u1[0] / u1n, u1[1] / u1n, u1[2] / u1n];
    var u2 = cross(v, u1);
    function mul(x) { return [A[0] * x[0] + A[1] * x[1] + A[2] * x[2], A[3] * x[0] + A[4] * x[1] + A[5] * x[2], A[6] * x[0] + A[7] * x[1] + A[8] * x[2]]; }
    var Au1 = mul(u1), Au2 = mul(u2);
    var c11 = dot(u1, Au1), c22 = dot(u2, Au2), c12 = dot(u1, Au2);
    var mean = 0.5 * (c11 + c22), radius = Math.hypot(0.5 * (c11 - c22), c12);
    var hi2 = mean + radius, lo2 = mean - radius;
    var lmax = top ? lone : hi2, lmid = top ? hi2 : lo2, lmin = top ? lo2 : lone;
    if (det !== undefined && det !== null) {
      var prod = lmid * lmax;
      if (prod > 0.0) { lmin = Math.min(det / prod, lmid); }
    }
    lmid = Math.min(Math.max(lmid, lmin), lmax);
    out[0] = lmin; out[1] = lmid; out[2] = lmax;
    return out;
  }

  // stiffness eigenvalues at a regular pose from its factors (K = k sum n_i n_i^T / dth_i^2)
  var _K = new Float64Array(9), _sig = [0, 0, 0];
  function stiffnessFrom(n, dth, det, k, out) {
    for (var j = 0; j < 9; j++) { _K[j] = 0.0; }
    for (var i = 0; i < 3; i++) {
      var w = k / (dth[i] * dth[i]);
      for (var r = 0; r < 3; r++) {
        for (var s = 0; s < 3; s++) { _K[3 * r + s] += w * n[3 * i + r] * n[3 * i + s]; }
      }
    }
    var detK = k * k * k * det * det / ((dth[0] * dth[0]) * (dth[1] * dth[1]) * (dth[2] * dth[2]));
    sym3(_K, detK, _sig);
    out[0] = 1.0 / _sig[0];           // kappa_s
    out[1] = _sig[0] / _sig[2];       // eta_s
    return out;
  }
  function checkK(k) {
    if (k === undefined || k === null) { return 1.0; }
    if (typeof k === "string" && k.trim() !== "") { k = Number(k); }
    if (typeof k !== "number" || !isFinite(k) || k <= 0.0) { fail("InputError", "actuator stiffness k=" + k + " must be positive and finite"); }
    return k;
  }

  // --- geometric error model (Algorithm 1) -------------------------------------------
  // Forward kinematics at the eight corners theta_0 +/- eps, each in the assembly mode
  // nearest P_0 (of the two mirror images in the plane of the sphere centres).  Writes
  // dx, dy, dz, overall into out; returns false if a corner cannot assemble.
  var _pc = [0, 0, 0], _aux = {};
  function errorFrom(g, x, y, z, th, eps, out) {
    var mx = 0, my = 0, mz = 0, mo = 0;
    for (var c = 0; c < 8; c++) {
      var s = CORNERS[c];
      if (fkRad(g, th[0] + eps * s[0], th[1] + eps * s[1], th[2] + eps * s[2], _pc, _aux) !== 0) { return false; }
      var dn = Math.sqrt(_aux.dx * _aux.dx + _aux.dy * _aux.dy + _aux.dz * _aux.dz);
      var ux = _aux.dx / dn, uy = _aux.dy / dn, uz = _aux.dz / dn;
      var proj = 2.0 * ((_pc[0] - _aux.sx) * ux + (_pc[1] - _aux.sy) * uy + (_pc[2] - _aux.sz) * uz);
      var px = _pc[0], py = _pc[1], pz = _pc[2];
      var qx = px - proj * ux, qy = py - proj * uy, qz = pz - proj * uz;
      var dp = (px - x) * (px - x) + (py - y) * (py - y) + (pz - z) * (pz - z);
      var dq = (qx - x) * (qx - x) + (qy - y) * (qy - y) + (qz - z) * (qz - z);
      if (dq < dp) { px = qx; py = qy; pz = qz; dp = dq; }
      var ex = Math.abs(px - x), ey = Math.abs(py - y), ez = Math.abs(pz - z);
      if (ex > mx) { mx = ex; }
      if (ey > my) { my = ey; }
      if (ez > mz) { mz = ez; }
      var eo = Math.sqrt(dp);
      if (eo > mo) { mo = eo; }
    }
    out[0] = mx; out[1] = my; out[2] = mz; out[3] = mo;
    return true;
  }
  function checkEpsDeg(e) {
    if (typeof e === "string" && e.trim() !== "") { e = Number(e); }
    if (typeof e !== "number" || !isFinite(e) || !(e > 0 && e < 90)) {
      fail("InputError", "eps_deg must be positive and below 90 degrees, got " + e);
    }
    return e;
  }

  // --- workspace: the torus functions h_i of eq. 2.39 --------------------------------
  function hLeg(g, x, y, z, i) {
    var u = x * COS[i] + y * SIN[i] + (g.r - g.R), v = -x * SIN[i] + y * COS[i], w = z;
    var s = u * u + v * v + w * w + (g.a * g.a - g.b * g.b);
    return s * s - 4.0 * g.a * g.a * (u * u + w * w);
  }
  function hGrad(g, x, y, z, i, out) {
    var c = COS[i], sn = SIN[i];
    var u = x * c + y * sn + (g.r - g.R), v = -x * sn + y * c, w = z;
    var s = u * u + v * v + w * w + (g.a * g.a - g.b * g.b);
    var a2 = g.a * g.a;
    var hu = 4.0 * s * u - 8.0 * a2 * u, hv = 4.0 * s * v, hw = 4.0 * s * w - 8.0 * a2 * w;
    out[0] = hu * c - hv * sn; out[1] = hu * sn + hv * c; out[2] = hw;
    return s * s - 4.0 * a2 * (u * u + w * w);
  }
  function inside(g, x, y, z) { return hLeg(g, x, y, z, 0) <= 0 && hLeg(g, x, y, z, 1) <= 0 && hLeg(g, x, y, z, 2) <= 0; }
  function linspace(lo, hi, n) {     // numpy.linspace: i * step + start, the last one exact
    var out = new Float64Array(n), step = (hi - lo) / (n - 1);
    for (var i = 0; i < n; i++) { out[i] = i * step + lo; }
    out[n - 1] = hi;
    return out;
  }
  function boxArgs(box, center) {
    var size = triple(box, "box size", "edge lengths LX, LY, LZ");
    if (Math.min.apply(null, size) <= 0) { fail("InputError", "box size must be positive and finite; got " + list(size)); }
    return [size, triple(center, "box center", "x, y, z")];
  }
  // largest value of h_i over the box [lo, hi] from p, by projected gradient ascent with
  // a backtracking (Armijo) line search on the projection arc
  function ascend(g, i, p, lo, hi) {
    var gr = [0, 0, 0], x = p.slice(), f = hGrad(g, x[0], x[1], x[2], i, gr);
    var step = 1.0, span = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
    var gn = Math.sqrt(dot(gr, gr));
    if (gn > 0) { step = 0.1 * span / gn; }
    for (var it = 0; it < 500; it++) {
      var moved = false;
      for (var tries = 0; tries < 60; tries++) {
        var y = [0, 0, 0];
        for (var k = 0; k < 3; k++) { y[k] = Math.min(Math.max(x[k] + step * gr[k], lo[k]), hi[k]); }
        var dxv = [y[0] - x[0], y[1] - x[1], y[2] - x[2]];
        var fy = hLeg(g, y[0], y[1], y[2], i);
        if (fy >= f + 1e-4 * dot(gr, dxv) && fy > f) { x = y; moved = true; break; }
        step *= 0.5;
      }
      if (!moved) { break; }
      var fold = f;
      f = hGrad(g, x[0], x[1], x[2], i, gr);
      step *= 2.0;
      if (f - fold <= 1e-15 * Math.max(Math.abs(f), 1e-300)) { break; }
    }
    return {p: x, h: f};
  }
  function boxCheck(g, size, center, n) {
    n = n || 21;
    var lo = [0, 0, 0], hi = [0, 0, 0];
    for (var k = 0; k < 3; k++) { lo[k] = center[k] - size[k] / 2; hi[k] = center[k] + size[k] / 2; }
    var corners = true;
    for (var sx = -1; sx <= 1; sx += 2) {
      for (var sy = -1; sy <= 1; sy += 2) {
        for (var sz = -1; sz <= 1; sz += 2) {
          var cx = center[0] + 0.5 * sx * size[0], cy = center[1] + 0.5 * sy * size[1], cz = center[2] + 0.5 * sz * size[2];
          for (var i = 0; i < 3; i++) { if (!(hLeg(g, cx, cy, cz, i) < 0.0)) { corners = false; } }
        }
      }
    }
    var ax = linspace(lo[0], hi[0], n), ay = linspace(lo[1], hi[1], n), az = linspace(lo[2], hi[2], n);
    var worst = [-Infinity, -Infinity, -Infinity], at = [null, null, null];
    for (var ix = 0; ix < n; ix++) {
      for (var iy = 0; iy < n; iy++) {
        for (var iz = 0; iz < n; iz++) {
          for (var leg = 0; leg < 3; leg++) {
            var hv = hLeg(g, ax[ix], ay[iy], az[iz], leg);
            if (hv > worst[leg]) { worst[leg] = hv; at[leg] = [ax[ix], ay[iy], az[iz]]; }
          }
        }
      }
    }
    var bestH = -Infinity, bestP = null;
    for (var j = 0; j < 3; j++) {
      var res = ascend(g, j, at[j], lo, hi);
      if (worst[j] > bestH) { bestH = worst[j]; bestP = at[j]; }
      if (res.h > bestH) { bestH = res.h; bestP = res.p; }
    }
    var boxInside = bestH <= 0.0;
    return {corners_inside: corners, box_inside: boxInside, outside_point: boxInside ? null : bestP, worst_h: bestH};
  }

  // --- Brent's method: scipy/optimize/Zeros/brentq.c, step for step -------------------
  function brentq(f, xa, xb, xtol, rtol, iter) {
    var xpre = xa, xcur = xb, xblk = 0.0, fblk = 0.0, spre = 0.0, scur = 0.0, sbis, delta, stry, dpre, dblk;
    var fpre = f(xpre), fcur = f(xcur);
    if (fpre === 0) { return xpre; }
    if (fcur === 0) { return xcur; }
    if ((fpre < 0) === (fcur < 0)) { fail("DesignError", "brentq: f(a) and f(b) must have different signs"); }
    for (var i = 0; i < iter; i++) {
      if (fpre !== 0 && fcur !== 0 && ((fpre < 0) !== (fcur < 0))) {
        xblk = xpre; fblk = fpre; spre = scur = xcur - xpre;
      }
      if (Math.abs(fblk) < Math.abs(fcur)) {
        xpre = xcur; xcur = xblk; xblk = xpre;
        fpre = fcur; fcur = fblk; fblk = fpre;
      }
      delta = (xtol + rtol * Math.abs(xcur)) / 2;
      sbis = (xblk - xcur) / 2;
      if (fcur === 0 || Math.abs(sbis) < delta) { return xcur; }
      if (Math.abs(spre) > delta && Math.abs(fcur) < Math.abs(fpre)) {
        if (xpre === xblk) {
          stry = -fcur * (xcur - xpre) / (fcur - fpre);                       // interpolate
        } else {
          dpre = (fpre - fcur) / (xpre - xcur);                               // extrapolate
          dblk = (fblk - fcur) / (xblk - xcur);
          stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre));
        }
        if (2 * Math.abs(stry) < Math.min(Math.abs(spre), 3 * Math.abs(sbis) - delta)) {
          spre = scur; scur = stry;                                           // good short step
        } else {
          spre = sbis; scur = sbis;                                           // bisect
        }
      } else {
        spre = sbis; scur = sbis;
      }
      xpre = xcur; fpre = fcur;
      if (Math.abs(scur) > delta) { xcur += scur; } else { xcur += (sbis > 0 ? delta : -delta); }
      fcur = f(xcur);
    }
    fail("DesignError", "brentq did not converge after " + iter + " iterations");
  }

  // The points of the prescribed workspace's grid, prepared for Algorithm 1 at any eps:
  // theta_0 of every point, each checked reachable and regular (as deltalib refuses).
  // When the box is centred on y = 0 the robot's mirror symmetry in the plane y = 0 (leg 1
  // in it, legs 2 and 3 mirror images) gives the errors of row ny-1-j from those of row j,
  // so only the first ceil(ny/2) rows are kept (as deltalib's compiled path does).
  function prepareGrid(g, size, center, grid) {
    var ax = linspace(center[0] - size[0] / 2, center[0] + size[0] / 2, grid[0]);
    var ay = linspace(center[1] - size[1] / 2, center[1] + size[1] / 2, grid[1]);
    var az = linspace(center[2] - size[2] / 2, center[2] + size[2] / 2, grid[2]);
    var ny = center[1] === 0 ? Math.ceil(grid[1] / 2) : grid[1];
    var N = grid[0] * ny * grid[2];
    var P = new Float64Array(3 * N), T = new Float64Array(3 * N);
    var th, n = new Float64Array(9), dth = [0, 0, 0], m = 0;
    for (var ix = 0; ix < grid[0]; ix++) {
      for (var iy = 0; iy < ny; iy++) {
        for (var iz = 0; iz < grid[2]; iz++) {
          var p = [ax[ix], ay[iy], az[iz]];
          th = ikChecked(g, p);
          checkRegular(g, p, th, n, dth);
          P[3 * m] = p[0]; P[3 * m + 1] = p[1]; P[3 * m + 2] = p[2];
          T[3 * m] = th[0]; T[3 * m + 1] = th[1]; T[3 * m + 2] = th[2];
          m++;
        }
      }
    }
    return {P: P, T: T, N: N, total: grid[0] * grid[1] * grid[2]};
  }
  // u, v, w of eq. 5.1: the largest x, y, z errors over the prepared grid at eps (rad)
  function gridErrors(g, pts, eps) {
    var e = [0, 0, 0, 0], th = [0, 0, 0], best = [-Infinity, -Infinity, -Infinity];
    for (var m = 0; m < pts.N; m++) {
      th[0] = pts.T[3 * m]; th[1] = pts.T[3 * m + 1]; th[2] = pts.T[3 * m + 2];
      var x = pts.P[3 * m], y = pts.P[3 * m + 1], z = pts.P[3 * m + 2];
      if (!errorFrom(g, x, y, z, th, eps, e)) {
        fail("AssemblyError", "point " + list([x, y, z]) + ": a corner of the input box theta_0 +/- " + g6(eps) +
             " rad cannot assemble with " + g.name);
      }
      if (e[0] > best[0]) { best[0] = e[0]; }
      if (e[1] > best[1]) { best[1] = e[1]; }
      if (e[2] > best[2]) { best[2] = e[2]; }
    }
    return best;
  }

  var AXES = ["x", "y", "z"];
  // Level 2 in two steps, so that the explorer keeps the first while only the targets move:
  // level2Prepare(G, box, {center, grid}) checks the geometry, the box and every grid point
  // and returns errorsAt(eps_rad) (u, v, w of eq. 5.1, cached per eps);
  // level2Solve(prep, accuracy, eps_deg) runs Brent's method on each axis.
  function level2Prepare(G, box, opts) {
    opts = opts || {};
    var g = geometry(G);
    var grid = opts.grid === undefined || opts.grid === null ? GRID : opts.grid;
    if (!Array.isArray(grid) || grid.length !== 3 || !grid.every(function (k) { return Number.isInteger(k) && k >= 2; })) {
      fail("InputError", "grid must be three integers >= 2 like 80,80,40, got " + JSON.stringify(grid));
    }
    var center = opts.center === undefined || opts.center === null ? home(g) : opts.center;
    var args = boxArgs(box, center);
    var pts = prepareGrid(g, args[0], args[1], grid);
    var cache = new Map();
    function errorsAt(eps) {
      if (!cache.has(eps)) { cache.set(eps, gridErrors(g, pts, eps)); }
      return cache.get(eps);
    }
    return {g: g, points: pts.total, evaluated: pts.N, grid: grid.slice(), errorsAt: errorsAt};
  }
  function level2Solve(prep, accuracy, epsDeg) {
    var targets = triple(accuracy, "accuracy targets", "dx, dy, dz");
    if (Math.min.apply(null, targets) <= 0) {
      fail("DesignError", "accuracy targets must be three positive numbers dx, dy, dz; got " + list(targets));
    }
    var iv = epsDeg === undefined || epsDeg === null ? EPS_INTERVAL_DEG : epsDeg;
    if (!Array.isArray(iv) || iv.length !== 2 || !iv.every(function (v) { return typeof v === "number" && isFinite(v); })) {
      fail("InputError", "eps_deg must be two numbers [lo, hi], got " + JSON.stringify(iv));
    }
    var loDeg = iv[0], hiDeg = iv[1];
    if (!(0.0 < loDeg && loDeg < hiDeg && hiDeg < 90.0)) {
      fail("DesignError", "eps interval must satisfy 0 < eps_lo < eps_hi < 90 degrees; got " + list([loDeg, hiDeg]));
    }
    var errorsAt = prep.errorsAt, lo = loDeg * DEG, hi = hiDeg * DEG;
    var eLo = errorsAt(lo), eHi = errorsAt(hi);
    for (var i = 0; i < 3; i++) {
      if (eLo[i] - targets[i] > 0.0) {
        fail("DesignError", "the " + AXES[i] + " target " + g6(targets[i]) + " is not met at any eps in [" + g6(loDeg) + ", " +
             g6(hiDeg) + "] deg: already at eps = " + g6(loDeg) + " deg the largest " + AXES[i] + " error over W_P is " + g6(eLo[i]));
      }
    }
    var roots = [], notes = [];
    for (var j = 0; j < 3; j++) {
      if (eHi[j] - targets[j] <= 0.0) {
        roots.push(null);
        notes.push(AXES[j] + ": the target " + g6(targets[j]) + " holds at every eps up to " + g6(hiDeg) + " deg (largest " +
                   AXES[j] + " error there " + g6(eHi[j]) + "): no root in the interval");
        continue;
      }
      roots.push(brentq(function (e) { return errorsAt(e)[j] - targets[j]; }, lo, hi, 1e-12, 4 * EPS, 100));
    }
    var best = null, axis = null;
    roots.forEach(function (x, k) { if (x !== null && (best === null || x < best)) { best = x; axis = k; } });
    if (best === null) {
      fail("DesignError", "every target holds at every eps in [" + g6(loDeg) + ", " + g6(hiDeg) + "] deg, so eps_d exceeds " +
           g6(hiDeg) + " deg; widen the interval");
    }
    return {eps_d_deg: best * RAD, roots_deg: roots.map(function (x) { return x === null ? null : x * RAD; }),
            axis: AXES[axis], notes: notes, targets: targets};
  }

  // --- the built robot (deltalib.tolerance): unequal legs, rotated base joints ----------
  // Leg i's sphere centre S_i = (R_i + a_i cos th_i) e_i + a_i sin th_i z - r_i E_i, e_i the
  // nominal E_i rotated by dphi_i about z, radius b_i; writes (S_x, S_y, S_z, b_i) into
  // out[o..o+3].  th: the built angle theta_i + dtheta_i (rad).
  function builtCentre(g, i, da, db, dR, dr, dphi, th, out, o) {
    var a = g.a + da, R = g.R + dR, r = g.r + dr, c = Math.cos(dphi), s = Math.sin(dphi);
    var ex = c * COS[i] - s * SIN[i], ey = c * SIN[i] + s * COS[i];
    var radial = R + a * Math.cos(th);
    out[o] = radial * ex - r * COS[i];
    out[o + 1] = radial * ey - r * SIN[i];
    out[o + 2] = a * Math.sin(th);
    out[o + 3] = g.b + db;
  }
  // The intersection of three spheres of unequal radii (deltalib.tolerance._three_spheres):
  // centres and radii at S[o0..o0+3], S[o1..], S[o2..]; on the side of the plane of the
  // centres where ref lies (ref null: the larger z).  Writes P into out; returns false where
  // the spheres do not meet or the centres are collinear.
  function threeSpheres(S, o0, o1, o2, ref, out) {
    var x0 = S[o0], y0 = S[o0 + 1], z0 = S[o0 + 2], b0 = S[o0 + 3];
    var n2x = S[o1] - x0, n2y = S[o1 + 1] - y0, n2z = S[o1 + 2] - z0, b1 = S[o1 + 3];
    var n3x = S[o2] - x0, n3y = S[o2 + 1] - y0, n3z = S[o2 + 2] - z0, b2 = S[o2 + 3];
    var dx = n2y * n3z - n2z * n3y, dy = n2z * n3x - n2x * n3z, dz = n2x * n3y - n2y * n3x;
    var dd = dx * dx + dy * dy + dz * dz, b0sq = b0 * b0;
    var c2 = 0.5 * (n2x * n2x + n2y * n2y + n2z * n2z + b0sq - b1 * b1);
    var c3 = 0.5 * (n3x * n3x + n3y * n3y + n3z * n3z + b0sq - b2 * b2);
    var qx = (c2 * (n3y * dz - n3z * dy) + c3 * (dy * n2z - dz * n2y)) / dd;
    var qy = (c2 * (n3z * dx - n3x * dz) + c3 * (dz * n2x - dx * n2z)) / dd;
    var qz = (c2 * (n3x * dy - n3y * dx) + c3 * (dx * n2y - dy * n2x)) / dd;
    var h2 = (b0sq - (qx * qx + qy * qy + qz * qz)) / dd;
    var big = Math.max(Math.abs(x0), Math.abs(y0), Math.abs(z0), Math.abs(S[o1]), Math.abs(S[o1 + 1]), Math.abs(S[o1 + 2]),
                       Math.abs(S[o2]), Math.abs(S[o2 + 1]), Math.abs(S[o2 + 2]));
    var scale = big * big * big * big + 1e-300;
    if (!(dd > 1e-24 * scale && h2 >= 0.0)) { return false; }
    var side = ref === null ? dz : (ref[0] - x0 - qx) * dx + (ref[1] - y0 - qy) * dy + (ref[2] - z0 - qz) * dz;
    var t = (side >= 0.0 ? 1.0 : -1.0) * Math.sqrt(h2);
    out[0] = x0 + qx + t * dx;
    out[1] = y0 + qy + t * dy;
    out[2] = z0 + qz + t * dz;
    return true;
  }
  var PARAMS = ["a", "b", "R", "r", "phi", "theta"];
  function deviationVector(q) {
    if (!Array.isArray(q) || q.length !== 18) {
      fail("InputError", "deviation must be 18 numbers (da_1..3, db_1..3, dR_1..3, dr_1..3, dphi_1..3 deg, dtheta_1..3 deg); got " +
           (Array.isArray(q) ? q.length + " values" : JSON.stringify(q)));
    }
    q.forEach(function (v, j) {
      if (typeof v !== "number" || !isFinite(v)) {
        fail("InputError", "deviation contains NaN or inf at index " + j + " (" + PARAMS[Math.floor(j / 3)] + "_" + (j % 3 + 1) + ")");
      }
    });
    return q.map(function (v, j) { return j >= 12 ? v * DEG : v; });
  }
  function builtFk(G, thetaDeg, deviation, reference) {
    var g = geometry(G);
    var th = triple(thetaDeg, "theta_deg", "theta_11, theta_12, theta_13 in degrees").map(function (t) { return t * DEG; });
    var q = deviationVector(deviation);
    var ref = reference === undefined || reference === null ? null : triple(reference, "reference", "x, y, z");
    var S = new Float64Array(12), out = [0, 0, 0];
    for (var i = 0; i < 3; i++) { builtCentre(g, i, q[i], q[3 + i], q[6 + i], q[9 + i], q[12 + i], th[i] + q[15 + i], S, 4 * i); }
    if (!threeSpheres(S, 0, 4, 8, ref, out)) {
      fail("AssemblyError", "the robot built with deviations " + list(deviation) + " cannot assemble at theta = " + degList(th) +
           " deg with " + g.name + ": the legs' spheres do not meet");
    }
    return {point: out};
  }
  function checkTolerances(g, T, A, eps) {
    [["tol_length", T], ["tol_angle_deg", A], ["eps_deg", eps]].forEach(function (p) {
      if (typeof p[1] !== "number" || !isFinite(p[1]) || p[1] < 0) { fail("InputError", p[0] + "=" + p[1] + " must be finite and non-negative"); }
    });
    if (A * DEG >= Math.PI / 2 || eps * DEG >= Math.PI / 2) {
      fail("InputError", "angle tolerances must be below 90 degrees; got tol_angle_deg=" + A + ", eps_deg=" + eps);
    }
    var shortest = Math.min(g.a, g.b, g.R, g.r);
    if (T >= shortest) { fail("InputError", "tol_length = " + g6(T) + " is not smaller than the shortest nominal length " + g6(shortest)); }
  }
  // linear (first order) estimate at P with nominal angles th (deltalib.tolerance.linear):
  // e = Jp^-1 l, l_i = sum_kind k_i,kind q_i,kind; per axis sum_i |Jp^-1_ki| sigma_i,
  // overall the largest |Jp^-1 (s_i sigma_i)| over the 8 sign patterns.
  function linearAt(g, P, th, tol, out) {
    var n = [], sigma = [0, 0, 0];
    for (var i = 0; i < 3; i++) {
      var ct = Math.cos(th[i]), st = Math.sin(th[i]), radial = g.R + g.a * ct;
      var sx = radial * COS[i] - g.r * COS[i], sy = radial * SIN[i] - g.r * SIN[i], sz = g.a * st;
      var nx = (P[0] - sx) / g.b, ny = (P[1] - sy) / g.b, nz = (P[2] - sz) / g.b;
      n.push([nx, ny, nz]);
      var ne = nx * COS[i] + ny * SIN[i], nep = -nx * SIN[i] + ny * COS[i];
      var k = [ct * ne + st * nz, 1.0, ne, -ne, radial * nep, g.a * (-st * ne + ct * nz)];
      for (var j = 0; j < 6; j++) { sigma[i] += Math.abs(k[j]) * tol[j]; }
    }
    var c = [cross(n[1], n[2]), cross(n[2], n[0]), cross(n[0], n[1])], det = dot(n[0], c[0]);
    if (!(Math.abs(det) > 1e-9)) {
      fail("SingularityError", "point " + list(P) + " is at a type II singularity of " + g.name + " (det Jp = " + Number(det).toPrecision(3) + ")");
    }
    for (var ax = 0; ax < 3; ax++) {
      out[ax] = 0;
      for (var l = 0; l < 3; l++) { out[ax] += Math.abs(c[l][ax] / det) * sigma[l]; }
    }
    var best = 0;
    CORNERS.forEach(function (sg) {
      var m = [0, 0, 0];
      for (var l = 0; l < 3; l++) { for (var a2 = 0; a2 < 3; a2++) { m[a2] += c[l][a2] / det * sg[l] * sigma[l]; } }
      best = Math.max(best, Math.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]));
    });
    out[3] = best;
  }
  // worst case over every vertex of the tolerance box at P (deltalib.tolerance.worst_case,
  // method "enumerate"): each leg's 2^m_leg built centres once, then every triple.
  function worstAt(g, P, th, tol, out) {
    var active = [0, 1, 2, 3, 4, 5].filter(function (j) { return tol[j] > 0; });
    var legs = [], count = 1;
    out[0] = out[1] = out[2] = out[3] = 0;
    if (!active.length) { return 1; }
    for (var i = 0; i < 3; i++) {
      var nc = 1 << active.length, S = new Float64Array(4 * nc);
      for (var v = 0; v < nc; v++) {
        var d = [0, 0, 0, 0, 0, 0];
        active.forEach(function (j, bit) { d[j] = ((v >> bit) & 1) ? -tol[j] : tol[j]; });
        builtCentre(g, i, d[0], d[1], d[2], d[3], d[4], th[i] + d[5], S, 4 * v);
      }
      legs.push(S);
      count *= nc;
    }
    var S3 = new Float64Array(12), p = [0, 0, 0], n0 = legs[0].length / 4;
    var mx = 0, my = 0, mz = 0, mo = 0;
    for (var i0 = 0; i0 < n0; i0++) {
      for (var k = 0; k < 4; k++) { S3[k] = legs[0][4 * i0 + k]; }
      for (var i1 = 0; i1 < n0; i1++) {
        for (k = 0; k < 4; k++) { S3[4 + k] = legs[1][4 * i1 + k]; }
        for (var i2 = 0; i2 < n0; i2++) {
          var o = 4 * i2, L = legs[2];
          S3[8] = L[o]; S3[9] = L[o + 1]; S3[10] = L[o + 2]; S3[11] = L[o + 3];
          if (!threeSpheres(S3, 0, 4, 8, P, p)) { return -1; }
          var ex = p[0] - P[0], ey = p[1] - P[1], ez = p[2] - P[2];
          var ax = Math.abs(ex), ay = Math.abs(ey), az = Math.abs(ez), e = Math.sqrt(ex * ex + ey * ey + ez * ez);
          if (ax > mx) { mx = ax; }
          if (ay > my) { my = ay; }
          if (az > mz) { mz = az; }
          if (e > mo) { mo = e; }
        }
      }
    }
    out[0] = mx; out[1] = my; out[2] = mz; out[3] = mo;
    return count;
  }
  function tolerance(G, P, tolLength, tolAngleDeg, epsDeg) {
    var g = geometry(G);
    P = triple(P, "point", "x, y, z");
    checkTolerances(g, tolLength, tolAngleDeg, epsDeg);
    var tol = [tolLength, tolLength, tolLength, tolLength, tolAngleDeg * DEG, epsDeg * DEG];
    var th = ikChecked(g, P), lin = [0, 0, 0, 0], wc = [0, 0, 0, 0];
    linearAt(g, P, th, tol, lin);
    var count = worstAt(g, P, th, tol, wc);
    if (count < 0) {
      fail("AssemblyError", "a robot built within the tolerances cannot assemble near the point " + list(P) + " of " + g.name +
           ": the legs' spheres do not meet");
    }
    function est(v) { return {dx: v[0], dy: v[1], dz: v[2], overall: v[3]}; }
    return {linear: est(lin), worst_case: est(wc), vertices: count};
  }

  // --- the public functions (the command line's quantities and JSON keys) --------------
  function ik(G, P) {
    var g = geometry(G);
    P = triple(P, "point", "x, y, z");
    var th = ikChecked(g, P);
    return {theta_deg: th.map(function (t) { return t * RAD; })};
  }
  function fk(G, thetaDeg) {
    var g = geometry(G);
    var td = triple(thetaDeg, "theta_deg", "theta_11, theta_12, theta_13 in degrees");
    var th = td.map(function (t) { return t * DEG; }), out = [0, 0, 0], aux = {};
    var code = fkRad(g, th[0], th[1], th[2], out, aux);
    if (code === 1) { fail("AssemblyError", "theta = " + degList(th) + " deg: the three sphere centres are collinear"); }
    if (code === 2) {
      fail("AssemblyError", "theta = " + degList(th) + " deg cannot assemble with " + g.name +
           ": the legs' spheres do not meet (b is shorter than the circumradius of the centres by " + g6(aux.short) + ")");
    }
    return {point: out};
  }
  function workspace(G, box, center) {
    var g = geometry(G);
    var args = boxArgs(box, center === undefined || center === null ? home(g) : center);
    var res = boxCheck(g, args[0], args[1], 21);
    return {corners_inside: res.corners_inside, box_inside: res.box_inside, outside_point: res.outside_point};
  }
  function stiffness(G, P, k) {
    var g = geometry(G);
    P = triple(P, "point", "x, y, z");
    k = checkK(k);
    var th = ikChecked(g, P), n = new Float64Array(9), dth = [0, 0, 0];
    var det = checkRegular(g, P, th, n, dth), out = [0, 0];
    stiffnessFrom(n, dth, det, k, out);
    return {stiffness_index: out[0], condition_index: out[1]};
  }
  function error(G, P, epsDeg) {
    var g = geometry(G);
    P = triple(P, "point", "x, y, z");
    var eps = checkEpsDeg(epsDeg) * DEG;
    var th = ikChecked(g, P), n = new Float64Array(9), dth = [0, 0, 0];
    checkRegular(g, P, th, n, dth);
    var e = [0, 0, 0, 0];
    if (!errorFrom(g, P[0], P[1], P[2], th, eps, e)) {
      fail("AssemblyError", "point " + list(P) + ": a corner of the input box theta_0 +/- " + g6(eps) + " rad cannot assemble with " + g.name);
    }
    return {dx: e[0], dy: e[1], dz: e[2], overall: e[3]};
  }
  function level2(G, box, accuracy, opts) {
    opts = opts || {};
    geometry(G);
    triple(accuracy, "accuracy targets", "dx, dy, dz");   // deltalib checks the targets first
    var r = level2Solve(level2Prepare(G, box, opts), accuracy, opts.eps_deg);
    return {eps_d_deg: r.eps_d_deg, roots_deg: r.roots_deg, axis: r.axis, notes: r.notes, model: "geometric"};
  }

  // --- for the explorers: whole planes and sections, NaN where there is no value --------
  // Distance from c (inside W) to the boundary of W along the unit direction d, by
  // bisection (deltalib.accuracy.boundary_distance).
  function boundaryDistance(g, c, d, iters) {
    var lo = 0.0, hi = g.a + g.b + g.R + g.r;
    for (var it = 0; it < (iters || 60); it++) {
      var mid = 0.5 * (lo + hi);
      if (inside(g, c[0] + mid * d[0], c[1] + mid * d[1], c[2] + mid * d[2])) { lo = mid; } else { hi = mid; }
    }
    return lo;
  }
  // half-width of the square grid covering the section z of W (plane_points' default),
  // or 0 if (0, 0, z) is outside W
  function planeHalfWidth(g, z) {
    if (!inside(g, 0, 0, z)) { return 0.0; }
    var best = 0.0;
    for (var k = 0; k < 72; k++) {
      var t = 5.0 * k * DEG;
      best = Math.max(best, boundaryDistance(g, [0, 0, z], [Math.cos(t), Math.sin(t), 0.0], 40));
    }
    return 1.02 * best;
  }
  // J = Jp^-1 J_theta from the rows n_i of Jp: Jp^-1 has the columns (n_2 x n_3, n_3 x n_1,
  // n_1 x n_2) / det Jp (deltalib.kinematics._jacobian_from); J row-major into out
  function jacobianFrom(n, dth, det, out) {
    var r0 = [n[0], n[1], n[2]], r1 = [n[3], n[4], n[5]], r2 = [n[6], n[7], n[8]];
    var cols = [cross(r1, r2), cross(r2, r0), cross(r0, r1)];
    for (var i = 0; i < 3; i++) { for (var j = 0; j < 3; j++) { out[3 * i + j] = cols[j][i] * (dth[j] / det); } }
    return out;
  }
  // the Jacobian error model's figures at a regular pose (deltalib.accuracy.inverse_condition)
  function inverseConditionF(n, dth, det) {
    var J = jacobianFrom(n, dth, det, new Float64Array(9)), jf = 0;
    for (var k = 0; k < 9; k++) { jf += J[k] * J[k]; }
    var jinv = 1.0 / (dth[0] * dth[0]) + 1.0 / (dth[1] * dth[1]) + 1.0 / (dth[2] * dth[2]);
    return 1.0 / (Math.sqrt(jf) * Math.sqrt(jinv) / 3.0);
  }
  // first-order overall error eps max_s |J s| over the corner signs (deltalib.accuracy.first_order_error)
  function firstOrderOverall(n, dth, det, eps) {
    var J = jacobianFrom(n, dth, det, new Float64Array(9)), best = 0;
    for (var c = 0; c < 8; c++) {
      var s = CORNERS[c], m = 0;
      for (var i = 0; i < 3; i++) { var v = J[3 * i] * s[0] + J[3 * i + 1] * s[1] + J[3 * i + 2] * s[2]; m += v * v; }
      if (Math.sqrt(m) > best) { best = Math.sqrt(m); }
    }
    return eps * best;
  }
  // a map over the n x n grid of the plane z: values[iy][ix] (plotly's heatmap rows are y)
  // of "kappa", "log10kappa", "eta" (param: k), "dx", "dy", "dz", "overall" (log10 of the
  // geometric model's errors, param: eps_rad), "inv2", "invF" (the inverse condition
  // numbers of J, 2-norm and Frobenius with its 1/3) or "ratio" (first-order over
  // geometric overall error, param: eps_rad).
  function planeMap(G, z, n, which, param, halfWidth) {
    var g = geometry(G);
    var hw = halfWidth || planeHalfWidth(g, z);
    if (!(hw > 0)) { return {x: [], y: [], z: [], valid: 0, halfWidth: 0}; }
    var xs = Array.from(linspace(-hw, hw, n)), rows = [], valid = 0;
    var th = [0, 0, 0], nn = new Float64Array(9), dth = [0, 0, 0], s = [0, 0], e = [0, 0, 0, 0];
    var stiff = which === "kappa" || which === "log10kappa" || which === "eta";
    var pick = {dx: 0, dy: 1, dz: 2, overall: 3}[which];
    for (var iy = 0; iy < n; iy++) {
      var row = new Array(n);
      for (var ix = 0; ix < n; ix++) {
        var x = xs[ix], y = xs[iy], v = null;
        if (ikRad(g, x, y, z, th, null) === 0) {
          var det = factors(g, x, y, z, th, nn, dth);
          if (singular(g, det, dth, null) === 0) {
            if (stiff) {
              stiffnessFrom(nn, dth, det, param, s);
              v = which === "eta" ? s[1] : (which === "kappa" ? s[0] : Math.log10(s[0]));
            } else if (which === "inv2") {
              stiffnessFrom(nn, dth, det, 1.0, s);
              v = 1.0 / Math.sqrt(1.0 / s[1]);
            } else if (which === "invF") {
              v = inverseConditionF(nn, dth, det);
            } else if (errorFrom(g, x, y, z, th, param, e)) {
              v = which === "ratio" ? firstOrderOverall(nn, dth, det, param) / e[3] : Math.log10(e[pick]);
            }
          }
        }
        if (v !== null && isFinite(v)) { valid++; } else { v = null; }
        row[ix] = v;
      }
      rows.push(row);
    }
    return {x: xs, y: xs.slice(), z: rows, valid: valid, halfWidth: hw};
  }
  // inside/outside of W on the plane z over [-hw, hw]^2: rows[iy][ix] = 1 inside, null outside
  function section(G, z, n, hw) {
    var g = geometry(G);
    var xs = Array.from(linspace(-hw, hw, n)), rows = [];
    for (var iy = 0; iy < n; iy++) {
      var row = new Array(n);
      for (var ix = 0; ix < n; ix++) { row[ix] = inside(g, xs[ix], xs[iy], z) ? 1 : null; }
      rows.push(row);
    }
    return {x: xs, y: xs.slice(), z: rows};
  }
  // the robot's joints at P (deltalib.plots.robot_points): A, B, C per leg, theta (rad)
  function robotPoints(G, P) {
    var g = geometry(G);
    P = triple(P, "point", "x, y, z");
    var th = ikChecked(g, P), A = [], B = [], C = [];
    for (var i = 0; i < 3; i++) {
      A.push([g.R * COS[i], g.R * SIN[i], 0.0]);
      B.push([A[i][0] + g.a * Math.cos(th[i]) * COS[i], A[i][1] + g.a * Math.cos(th[i]) * SIN[i], g.a * Math.sin(th[i])]);
      C.push([P[0] + g.r * COS[i], P[1] + g.r * SIN[i], P[2]]);
    }
    return {A: A, B: B, C: C, P: P, theta: th, F: [[-SIN[0], COS[0], 0], [-SIN[1], COS[1], 0], [-SIN[2], COS[2], 0]]};
  }

  // --- firmware: Klipper's rotary_delta configuration and the machine it describes -----
  // (deltalib.firmware.klipper, deltalib.frames).  klipperConfig(text) reads the
  // configuration as deltalib does (the same sections, defaults, refusals) and returns the
  // robot and the machine of `deltalib import --json` ({robot, machine}, without the
  // source's name); klipperFk, klipperIk and klipperError are `deltalib fk / ik / error
  // --robot FILE` of the imported robot, in Klipper's frame (x, y, z mm above the bed, arm
  // angles positive up, steppers a, b, c).  Klipper's stepper k at `angle` alpha_k is the
  // thesis leg at phi = alpha_k + 90 degrees (c, a, b are legs 1, 2, 3), X = -y, Y = x,
  // Z = shoulder_height - z, theta = -s.
  var KLIPPER_ORDER = [2, 0, 1];            // the stepper of thesis leg i
  var STEPPERS = ["stepper_a", "stepper_b", "stepper_c"];
  var KIN_SECTIONS = {printer: 1, stepper_a: 1, stepper_b: 1, stepper_c: 1};
  var MAX_CONFIG = 4000000;
  function pyStrip(s) { return s.replace(/^\s+|\s+$/g, ""); }
  function pyNumber(text, where, opts) {
    opts = opts || {};
    var t = pyStrip(String(text)), v;
    if (opts.integer) {
      if (!/^[+-]?\d+$/.test(t)) { fail("FirmwareError", where + " = '" + t + "' is not an integer"); }
      v = parseInt(t, 10);
    } else {
      var finite = /^[+-]?((\d+(\.\d*)?)|(\.\d+))([eE][+-]?\d+)?$/.test(t);
      var special = /^[+-]?(inf|infinity|nan)$/i.test(t);
      if (!finite && !special) { fail("FirmwareError", where + " = '" + t + "' is not a number"); }
      v = finite ? Number(t) : NaN;
      if (!isFinite(v)) { fail("FirmwareError", where + " = '" + t + "' is not finite"); }
    }
    if (opts.positive && !(v > 0)) { fail("FirmwareError", where + " = '" + t + "' must be positive"); }
    if (opts.atLeast !== undefined && v < opts.atLeast) { fail("FirmwareError", where + " = '" + t + "' must be at least " + opts.atLeast); }
    return v;
  }
  function stripComment(v) {
    var m = /\s[#;]/.exec(v);
    return pyStrip(m ? v.slice(0, m.index) : v);
  }
  function klipperSections(text, source) {
    if (typeof text !== "string") { fail("FirmwareError", source + ": a configuration is text, got " + typeof text); }
    if (text.length > MAX_CONFIG) { fail("FirmwareError", source + " holds " + text.length + " characters, more than a configuration may"); }
    for (var i = 0; i < text.length; i++) {
      var ch = text.charCodeAt(i);
      if (ch < 32 && ch !== 9 && ch !== 10 && ch !== 13 && ch !== 12 && ch !== 11) {
        fail("FirmwareError", source + " is not text: control character " + ch + " on line " + (text.slice(0, i).split("\n").length));
      }
    }
    if (text.charCodeAt(0) === 0xfeff) { text = text.slice(1); }
    var lines = text.split(/\r\n|[\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029]/);
    var main = [], auto = [], inAuto = false;
    lines.forEach(function (line, k) {
      var n = k + 1;
      if (pyStrip(line).indexOf("#*# <") === 0 && line.indexOf("SAVE_CONFIG") >= 0) { inAuto = true; return; }
      if (inAuto) {
        if (line.indexOf("#*#") === 0) {
          var body = line.charAt(3) === " " ? line.slice(4) : line.slice(3);
          if (auto.length || pyStrip(body).charAt(0) === "[") { auto.push([n, body]); }
        }
        return;
      }
      main.push([n, line]);
    });
    var out = {};
    readLines(main, out, source, false);
    if (auto.length) { readLines(auto, out, source, true); }
    return out;
  }
  function readLines(lines, out, source, override) {
    var seen = {}, section = null, key = null;
    lines.forEach(function (item) {
      var n = item[0], raw = item[1], stripped = pyStrip(raw);
      if (!stripped || stripped.charAt(0) === "#" || stripped.charAt(0) === ";") { return; }
      if ((raw.charAt(0) === " " || raw.charAt(0) === "\t") && key !== null && section !== null) {
        var prev = out[section][key];
        out[section][key] = [pyStrip(prev[0] + "\n" + stripComment(raw)), prev[1]];
        return;
      }
      var m = /^\[(.+)\]\s*(?:[#;].*)?$/.exec(stripped);
      if (m) {
        section = pyStrip(m[1]); key = null;
        if (Object.prototype.hasOwnProperty.call(seen, section) && KIN_SECTIONS[section]) {
          fail("FirmwareError", source + ": section [" + section + "] is given twice (lines " + seen[section] + " and " + n + ")");
        }
        if (!Object.prototype.hasOwnProperty.call(seen, section)) { seen[section] = n; }
        if (!Object.prototype.hasOwnProperty.call(out, section)) { out[section] = {}; }
        return;
      }
      m = /^([^:=\s][^:=]*?)\s*[:=]\s*(.*)$/.exec(stripped);
      if (!m) { fail("FirmwareError", source + ": line " + n + " is not 'key: value': " + stripped.slice(0, 60)); }
      if (section === null) { fail("FirmwareError", source + ": line " + n + ": option '" + m[1] + "' before any [section]"); }
      key = pyStrip(m[1]).toLowerCase();
      var value = m[2] ? stripComment(m[2]) : "";
      if (Object.prototype.hasOwnProperty.call(out[section], key) && !override && KIN_SECTIONS[section]) {
        fail("FirmwareError", source + ": [" + section + "] key " + key + " is given twice (lines " + out[section][key][1] + " and " + n + ")");
      }
      out[section][key] = [value, n];
    });
  }
  function has(o, k) { return o && Object.prototype.hasOwnProperty.call(o, k); }
  function secGet(secs, section, key, source, dflt, opts) {
    if (has(secs[section], key)) {
      var v = secs[section][key];
      return pyNumber(v[0], source + ": [" + section + "] " + key + " (line " + v[1] + ")", opts);
    }
    return dflt;
  }
  function stepDeg(secs, section, source) {
    var s = secs[section] || {}, where = source + ": [" + section + "]";
    if (has(s, "rotation_distance")) { fail("FirmwareError", where + " rotation_distance is not valid for a rotary_delta stepper: give gear_ratio"); }
    if (has(s, "gear_ratio") && has(s, "step_distance")) { fail("FirmwareError", where + " gives both gear_ratio and step_distance: give one"); }
    if (has(s, "gear_ratio")) {
      var text = s.gear_ratio[0], ratio = 1.0;
      if (!pyStrip(text)) { fail("FirmwareError", where + " gear_ratio is empty"); }
      text.split(",").forEach(function (pair) {
        var parts = pair.split(":");
        if (parts.length !== 2) { fail("FirmwareError", where + " gear_ratio = '" + text + "' must be 'teeth:teeth' pairs separated by commas"); }
        var g1 = pyNumber(parts[0], where + " gear_ratio term", {positive: true});
        var g2 = pyNumber(parts[1], where + " gear_ratio term", {positive: true});
        ratio *= g1 / g2;
      });
      if (!has(s, "microsteps")) { fail("FirmwareError", where + " is missing the key microsteps (required with gear_ratio)"); }
      var ms = pyNumber(s.microsteps[0], where + " microsteps", {integer: true, atLeast: 1});
      var fs = 200;
      if (has(s, "full_steps_per_rotation")) {
        fs = pyNumber(s.full_steps_per_rotation[0], where + " full_steps_per_rotation", {integer: true, atLeast: 1});
        if (fs % 4) { fail("FirmwareError", where + " full_steps_per_rotation = " + fs + " must be a multiple of 4"); }
      }
      var step = 360.0 / (fs * ms * ratio);
      if (!(isFinite(step) && step > 0)) { fail("FirmwareError", where + " gear_ratio = '" + text + "' gives no finite step angle"); }
      return step;
    }
    if (has(s, "step_distance")) { return pyNumber(s.step_distance[0], where + " step_distance", {positive: true}) * RAD; }
    fail("FirmwareError", where + " is missing the key gear_ratio (with microsteps; or the older step_distance in radians)");
  }
  function mod360(x) { var m = x % 360.0; return m < 0 ? m + 360.0 : m + 0.0; }
  // A machine: legs in thesis order with D = A - c (base joint less the platform offset),
  // the arm plane's u and w (= z: Klipper's arms turn in vertical planes), a, b, theta0;
  // phi per leg, R, r; the frame's height; the firmware's data per stepper.
  function machineOf(p) {
    var legs = [], size = 0;
    for (var i = 0; i < 3; i++) {
      var phi = p.phiDeg[i] * DEG, c = Math.cos(phi), s = Math.sin(phi);
      var nom = [0.0, 120.0, 240.0].indexOf(p.phiDeg[i]);
      if (nom >= 0) { c = COS[nom]; s = SIN[nom]; }    // exact at the nominal angles (robot.cos_sin)
      legs.push({phi: phi, c: c, s: s, a: p.a[i], b: p.b[i], R: p.R, r: p.r,
                 D: [(p.R - p.r) * c, (p.R - p.r) * s, 0.0], u: [c, s, 0.0], w: [0.0, 0.0, 1.0]});
      size = Math.max(size, p.R, p.a[i], p.b[i], p.r);
    }
    return {legs: legs, height: p.height, size: size, nominal: p.nominal, p: p};
  }
  function legTheta(L, P, out) {           // deltalib.robot._roots for each leg; 0 or the bad leg
    for (var i = 0; i < L.length; i++) {
      var l = L[i];
      var dx = P[0] - l.D[0], dy = P[1] - l.D[1], dz = P[2] - l.D[2];
      var u = dx * l.u[0] + dy * l.u[1] + dz * l.u[2], w = dx * l.w[0] + dy * l.w[1] + dz * l.w[2];
      var v = -dx * l.u[1] + dy * l.u[0];
      var Gq = u * u + v * v + w * w + (l.a * l.a - l.b * l.b), Ec = 2.0 * l.a * u, Fc = 2.0 * l.a * w;
      var D = Ec * Ec + Fc * Fc - Gq * Gq, scale = Ec * Ec + Fc * Fc;
      var sqrtD = Math.sqrt(D > 0.0 ? D : 0.0), q = Fc + (Fc >= 0.0 ? sqrtD : -sqrtD);
      var ta = q / (Gq + Ec);
      if (isNaN(ta)) { ta = Infinity; }
      var tb = q === 0.0 ? Fc / (Gq + Ec) : (Gq - Ec) / q;
      var t = Math.abs(ta) < Math.abs(tb) ? ta : tb;
      if (!(D >= -1e-12 * Math.max(scale, 1e-300) && isFinite(t))) { return i + 1; }
      out[i] = 2.0 * Math.atan(t);
    }
    return 0;
  }
  function legCentres(L, th, S) {          // sphere centres and radii, 4 numbers a leg
    for (var i = 0; i < 3; i++) {
      var l = L[i], cs = Math.cos(th[i]), sn = Math.sin(th[i]);
      S[4 * i] = l.D[0] + l.a * (cs * l.u[0] + sn * l.w[0]);
      S[4 * i + 1] = l.D[1] + l.a * (cs * l.u[1] + sn * l.w[1]);
      S[4 * i + 2] = l.D[2] + l.a * (cs * l.u[2] + sn * l.w[2]);
      S[4 * i + 3] = l.b;
    }
  }
  var _S = new Float64Array(12);
  function machineFkThesis(m, th, ref, out) {
    if (m.nominal) { return fkRad(m.p.g, th[0], th[1], th[2], out, ref ? null : null) === 0; }
    legCentres(m.legs, th, _S);
    return threeSpheres(_S, 0, 4, 8, ref, out);
  }
  function toThesis(m, p) { return [-p[1], p[0], m.height - p[2]]; }
  function fromThesis(m, P) { return [P[1] + 0.0, -P[0] + 0.0, m.height - P[2]]; }
  function anglesToThesis(s) { return [-s[2], -s[0], -s[1]]; }
  function anglesFromThesis(t) { return [-t[1], -t[2], -t[0]]; }
  function klipperParse(text) {
    var source = "klipper config";
    var secs = klipperSections(text, source);
    var includes = Object.keys(secs).some(function (k) { return k.toLowerCase().indexOf("include") === 0; });
    var hint = includes ? " (the file has [include ...], which is not followed: paste the included file's sections into one)" : "";
    if (!has(secs, "printer")) { fail("FirmwareError", source + " has no [printer] section" + hint); }
    if (!has(secs.printer, "kinematics")) { fail("FirmwareError", source + ": [printer] is missing the key kinematics" + hint); }
    var kin = pyStrip(secs.printer.kinematics[0]);
    if (kin !== "rotary_delta") { fail("FirmwareError", source + ": [printer] kinematics = '" + kin + "' is not rotary_delta"); }
    ["shoulder_radius", "shoulder_height"].forEach(function (k) {
      if (!has(secs.printer, k)) { fail("FirmwareError", source + ": [printer] is missing the required key " + k + hint); }
    });
    var SR = secGet(secs, "printer", "shoulder_radius", source, null, {positive: true});
    var SH = secGet(secs, "printer", "shoulder_height", source, null, {positive: true});
    STEPPERS.forEach(function (st) { if (!has(secs, st)) { fail("FirmwareError", source + " has no [" + st + "] section" + hint); } });
    ["upper_arm_length", "lower_arm_length", "position_endstop"].forEach(function (k) {
      if (!has(secs.stepper_a, k)) { fail("FirmwareError", source + ": [stepper_a] is missing the required key " + k + hint); }
    });
    var ua = secGet(secs, "stepper_a", "upper_arm_length", source, null, {positive: true});
    var la = secGet(secs, "stepper_a", "lower_arm_length", source, null, {positive: true});
    var pea = secGet(secs, "stepper_a", "position_endstop", source, null, {});
    var arms = [], rods = [], angles = [], pes = [], steps = [];
    STEPPERS.forEach(function (st, k) {
      arms.push(secGet(secs, st, "upper_arm_length", source, ua, {positive: true}));
      rods.push(secGet(secs, st, "lower_arm_length", source, la, {positive: true}));
      angles.push(secGet(secs, st, "angle", source, [30.0, 150.0, 270.0][k], {}));
      pes.push(secGet(secs, st, "position_endstop", source, pea, {}));
      steps.push(stepDeg(secs, st, source));
    });
    var minZ = secGet(secs, "printer", "minimum_z_position", source, 0.0, {});
    if (has(secs.printer, "minimum_z_position") && minZ > Math.min.apply(null, pes)) {
      fail("FirmwareError", source + ": [printer] minimum_z_position = " + minZ + " is above the lowest position_endstop");
    }
    var r = SR, R = SR + r;
    var a = KLIPPER_ORDER.map(function (k) { return arms[k]; }), b = KLIPPER_ORDER.map(function (k) { return rods[k]; });
    var phiDeg = KLIPPER_ORDER.map(function (k) { return mod360(angles[k] + 90.0); });
    // deltalib.robot's checks of a robot: the lengths' range and ratio, the size, assembly
    var lengths = [R, r].concat(a, b), longest = Math.max.apply(null, lengths);
    lengths.forEach(function (x) {
      if (!(x >= 1e-300 && x <= 1e300)) { fail("FirmwareError", source + ": robot parameter " + g6(x) + " is outside the accepted range of a length"); }
      if (x < 1e-8 * longest) { fail("FirmwareError", source + ": robot parameter " + g6(x) + " is less than 1e-8 times the longest length"); }
    });
    if (longest >= Math.pow(2, 64)) { fail("FirmwareError", source + ": the robot's largest length " + g6(longest) + " is too large to compute in its unit"); }
    var nominal = phiDeg[0] === 0.0 && phiDeg[1] === 120.0 && phiDeg[2] === 240.0 && a[0] === a[1] && a[1] === a[2] &&
                  b[0] === b[1] && b[1] === b[2];
    var p = {R: R, r: r, a: a, b: b, phiDeg: phiDeg, height: SH, nominal: nominal,
             steps: steps, pes: pes, minZ: minZ, g: nominal ? {a: a[0], b: b[0], R: R, r: r} : null};
    var m = machineOf(p), home = [0, 0, 0];
    if (!machineFkThesis(m, [0, 0, 0], null, home)) {
      fail("FirmwareError", source + ": robot cannot assemble at theta = 0: the legs' spheres do not meet");
    }
    if (nominal) { var reach = R + a[0] - r; home = [0.0, 0.0, Math.sqrt(b[0] * b[0] - reach * reach)]; }
    m.home = home;
    for (var k = 0; k < 3; k++) {           // each arm reaches the centre at its endstop
      if (legTheta([m.legs[KLIPPER_ORDER.indexOf(k)]], toThesis(m, [0.0, 0.0, pes[k]]), [0])) {
        fail("FirmwareError", source + ": [" + STEPPERS[k] + "] position_endstop = " + pes[k] + ": the arm of " + STEPPERS[k] +
             " cannot reach the build centre at that height");
      }
    }
    return m;
  }
  function machineJson(m) {
    var p = m.p, legs = [];
    for (var i = 0; i < 3; i++) {
      legs.push({R: p.R, phi_deg: p.phiDeg[i], h: 0.0, tilt_radial_deg: 0.0, tilt_vertical_deg: 0.0, a: p.a[i], theta0_deg: 0.0,
                 b: p.b[i], r: p.r, psi_deg: p.phiDeg[i], hp: 0.0});
    }
    return {robot: {unit: "mm", frame: "klipper", legs: legs, home: m.home.slice()},
            machine: {frame: {name: "klipper", height: m.height, actuators: ["a", "b", "c"], legs_of_actuators: [2, 3, 1]},
                      firmware: {step_deg: p.steps.slice(), position_endstop: p.pes.slice(), minimum_z_position: p.minZ},
                      home: fromThesis(m, m.home), step_deg: Math.max.apply(null, p.steps)}};
  }
  function klipperConfig(text) { return machineJson(klipperParse(text)); }
  function machineIkChecked(m, P) {
    var th = [0, 0, 0];
    var leg = m.nominal ? ikRad(m.p.g, P[0], P[1], P[2], th, null) : legTheta(m.legs, P, th);
    if (leg) { fail("UnreachableError", "point " + list(fromThesis(m, P)) + " is outside the workspace: leg " + leg + " cannot reach it"); }
    return th;
  }
  function klipperFk(text, thetaDeg) {
    var m = klipperParse(text);
    var s = triple(thetaDeg, "theta_deg", "the arm angles of steppers a, b, c in degrees");
    if (Math.max.apply(null, s.map(Math.abs)) > 360) { fail("InputError", "theta_deg values must be within -360..360 degrees"); }
    var th = anglesToThesis(s.map(function (t) { return t * DEG; })), P = [0, 0, 0];
    if (!machineFkThesis(m, th, null, P)) { fail("AssemblyError", "theta = " + list(s) + " deg: the legs' spheres do not meet"); }
    return {point: fromThesis(m, P)};
  }
  function klipperIk(text, point) {
    var m = klipperParse(text);
    var P = toThesis(m, triple(point, "point", "x, y, z in Klipper's frame"));
    return {theta_deg: anglesFromThesis(machineIkChecked(m, P)).map(function (t) { return t * RAD; })};
  }
  // the geometric error model at P (thesis frame) for eps (rad): FK at the eight corners,
  // each in the assembly mode nearest P; [dx, dy, dz, overall] of the thesis axes or null
  var _c = [0, 0, 0];
  function machineErrorAt(m, P, th, eps, out) {
    if (m.nominal) { return errorFrom(m.p.g, P[0], P[1], P[2], th, eps, out); }
    var mx = 0, my = 0, mz = 0, mo = 0;
    for (var c = 0; c < 8; c++) {
      var s = CORNERS[c];
      if (!machineFkThesis(m, [th[0] + eps * s[0], th[1] + eps * s[1], th[2] + eps * s[2]], P, _c)) { return false; }
      var ex = Math.abs(_c[0] - P[0]), ey = Math.abs(_c[1] - P[1]), ez = Math.abs(_c[2] - P[2]);
      mx = Math.max(mx, ex); my = Math.max(my, ey); mz = Math.max(mz, ez); mo = Math.max(mo, Math.sqrt(ex * ex + ey * ey + ez * ez));
    }
    out[0] = mx; out[1] = my; out[2] = mz; out[3] = mo;
    return true;
  }
  function machineSingular(m, P, th) {     // 0 regular, 1 type I, 2 type II; measures
    var L = m.legs, n = [], dth = [0, 0, 0];
    for (var i = 0; i < 3; i++) {
      var l = L[i], cs = Math.cos(th[i]), sn = Math.sin(th[i]);
      var arm = [cs * l.u[0] + sn * l.w[0], cs * l.u[1] + sn * l.w[1], cs * l.u[2] + sn * l.w[2]];
      var tan = [-sn * l.u[0] + cs * l.w[0], -sn * l.u[1] + cs * l.w[1], -sn * l.u[2] + cs * l.w[2]];
      var v = [(P[0] - l.D[0] - l.a * arm[0]) / l.b, (P[1] - l.D[1] - l.a * arm[1]) / l.b, (P[2] - l.D[2] - l.a * arm[2]) / l.b];
      n.push(v);
      dth[i] = l.a * dot(v, tan) / l.a;
    }
    var det = dot(n[0], cross(n[1], n[2]));
    return {type1: Math.min(Math.abs(dth[0]), Math.abs(dth[1]), Math.abs(dth[2])), type2: Math.abs(det), det: det, dth: dth};
  }
  function klipperError(text, point, steps) {
    var m = klipperParse(text);
    var P = toThesis(m, triple(point, "point", "x, y, z in Klipper's frame"));
    if (typeof steps !== "number" || !isFinite(steps) || !(steps > 0)) { fail("InputError", "--eps-steps must be positive, got " + steps); }
    var eps = checkEpsDeg(steps * Math.max.apply(null, m.p.steps)) * DEG;
    var th = machineIkChecked(m, P);
    var sg = machineSingular(m, P, th);
    if (!(sg.type1 > SINGULAR_TOL) || !(sg.type2 > SINGULAR_TOL)) { fail("SingularityError", "point " + list(point) + " is at a singularity"); }
    var e = [0, 0, 0, 0];
    if (!machineErrorAt(m, P, th, eps, e)) { fail("AssemblyError", "point " + list(point) + ": a corner of the input box cannot assemble"); }
    return {dx: e[1], dy: e[0], dz: e[2], overall: e[3]};   // Klipper's x is the thesis's y
  }
  // Klipper's boundary checks (deltalib.firmware.klipper.limits): max_xy, min_z, max_z, limit_z
  function klipperLimits(m) {
    var p = m.p, ends = [], armZ = [];
    for (var k = 0; k < 3; k++) {
      var leg = KLIPPER_ORDER.indexOf(k), th = [0];
      legTheta([m.legs[leg]], toThesis(m, [0.0, 0.0, p.pes[k]]), th);
      var s = -th[0];
      ends.push(s * RAD);
      armZ.push(p.height + p.a[leg] * Math.sin(s) - p.b[leg]);
    }
    var SR = p.R - p.r;
    return {max_xy: Math.min(Math.min.apply(null, p.a.map(function (a) { return SR + a; })),
                             Math.min.apply(null, p.b.map(function (b) { return b - SR; }))),
            min_z: p.minZ, max_z: Math.min.apply(null, p.pes), limit_z: Math.min.apply(null, armZ), endstop_deg: ends};
  }
  // a map over the plane z (Klipper's frame) of the machine: "error" (log10 overall error at
  // eps, mm) or "usable" (2 usable: both singularity measures above the margins 0.1, 0.3,
  // 1 reachable only), on an n x n grid over [-hw, hw]^2; rows are y
  function machineMap(m, z, n, which, eps, hw) {
    var xs = Array.from(linspace(-hw, hw, n)), rows = [], valid = 0, th = [0, 0, 0], e = [0, 0, 0, 0];
    var home = m.home, th0 = [0, 0, 0];
    legTheta(m.legs, home, th0);
    var s0 = machineSingular(m, home, th0), sgn = s0.dth.map(Math.sign), dsg = Math.sign(s0.det);
    for (var iy = 0; iy < n; iy++) {
      var row = new Array(n);
      for (var ix = 0; ix < n; ix++) {
        var P = toThesis(m, [xs[ix], xs[iy], z]), v = null;
        if (legTheta(m.legs, P, th) === 0) {
          var sg = machineSingular(m, P, th);
          var regular = sg.type1 > SINGULAR_TOL && sg.type2 > SINGULAR_TOL;
          if (which === "usable") {
            var same = sg.dth.every(function (d, i) { return Math.sign(d) === sgn[i]; }) && Math.sign(sg.det) === dsg;
            v = regular && same && sg.type1 >= 0.1 && sg.type2 >= 0.3 ? 2 : 1;
          } else if (regular && machineErrorAt(m, P, th, eps, e)) {
            v = Math.log10(e[3]);
          }
        }
        if (v !== null && isFinite(v)) { valid++; } else { v = null; }
        row[ix] = v;
      }
      rows.push(row);
    }
    return {x: xs, y: xs.slice(), z: rows, valid: valid};
  }

  var api = {
    ik: ik, fk: fk, workspace: workspace, stiffness: stiffness, error: error, level2: level2,
    builtFk: builtFk, tolerance: tolerance,
    klipperConfig: klipperConfig, klipperFk: klipperFk, klipperIk: klipperIk, klipperError: klipperError,
    internal: {
      klipperParse: klipperParse, klipperLimits: klipperLimits, machineMap: machineMap, machineToThesis: toThesis,
      machineFromThesis: fromThesis,
      geometry: geometry, home: home, level2Prepare: level2Prepare, level2Solve: level2Solve, planeMap: planeMap, section: section,
      planeHalfWidth: planeHalfWidth, robotPoints: robotPoints, boxCheck: boxCheck, h: hLeg,
      brentq: brentq, linspace: linspace, GRID: GRID, EPS_INTERVAL_DEG: EPS_INTERVAL_DEG
    },
    version: "1"
  };
  root.deltalib = api;
  if (typeof module === "object" && module && module.exports) { module.exports = api; }
})(typeof window !== "undefined" ? window : globalThis);
