"""Estimation: the identified robot by nonlinear least squares, its standard errors, and
k-fold validation.

:func:`calibrate` takes the nominal robot (what the controller believes) and the
measurements, and

1. checks the data against the robot: the angles are not radians written as degrees
   (all within +-pi/2 and the measured positions fitting them far better read as
   radians), the poses are not all alike (their nominal positions span at least
   :data:`ALIKE_FRACTION` of the robot's size), every pose is reachable and regular;
2. decides what the data identify at the nominal robot
   (:func:`deltalib.calibration.identifiability`: the rank of the scaled identification
   Jacobian, the parameters fixed at nominal, O1-O4) and that there are more measured
   coordinates than identified parameters;
3. minimises the measured coordinates' residuals over the identified parameters with
   ``scipy.optimize.least_squares`` (trust-region reflective, the analytic Jacobian
   :func:`deltalib.robot.pose_sensitivity`, in the scaled units of
   :class:`~deltalib.calibration.identify.Scaling`), with the plain squared loss or a
   robust one (``"soft_l1"``, ``"huber"``) for outliers: a first plain fit gives the
   residuals' robust spread s (1.4826 times their median absolute deviation), and the
   robust fit starts there with ``f_scale`` = 1.345 s (Huber's constant) unless given;
4. computes the standard errors from the covariance at the solution,
   s^2 (J^T J)^-1, with s^2 the residuals' variance: their sum of squares over m - p
   (m measured coordinates, p identified parameters), or for a robust loss the square of
   their robust spread;
5. validates by k-fold cross-validation: the poses shuffled (``seed``) and split into K
   folds; each fold's poses predicted by the robot identified from the other folds (the
   same identified parameters); the held-out RMS and largest error over every measured
   coordinate.  An overfitted model shows as a held-out error well above the fit's.

With the tolerances the robot was built to (``prior_std``, :func:`tolerance_prior`) the
deviations from nominal enter the least squares as prior observations of zero: the
maximum a posteriori estimate, which keeps what the data barely see (the x and y of a
height probe) near nominal instead of following the noise.

Refusals (:class:`CalibrationError`, one line): too few measured coordinates for the
identified parameters (also in a training fold), poses all alike, a pose the nominal
robot cannot reach or that is singular, a fit that does not converge.  Errors are in the
robot's unit; RMS and maxima are over all measured coordinates (scalars), not per pose.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import optimize

from .. import budget, interrupt
from .. import robot as rb
from ..errors import DeltaError, SingularityError
from .identify import RANK_RTOL, Identifiability, identifiability, scaling_of
from .measurements import MeasurementError, Measurements

__all__ = ["LOSSES", "DEFAULT_FOLDS", "ALIKE_FRACTION", "MAX_NFEV", "CalibrationError",
           "Calibration", "calibrate", "fit_parameters", "cross_validate", "predict_errors",
           "tolerance_prior"]

LOSSES = ("linear", "soft_l1", "huber")
DEFAULT_FOLDS = 5
#: Poses whose nominal positions span less than this fraction of the robot's size (in every
#: direction) are "all alike".
ALIKE_FRACTION = 0.01
#: Most model evaluations of one least-squares fit.
MAX_NFEV = 200
#: Scaled residual given to a coordinate whose pose the trial robot cannot reach: one
#: robot size, so that the trust region rejects the step.
_BAD = 1.0
#: Peak bytes per pose of a fit: dP/dq (3 x 33 doubles) and its copies, the Jacobian's rows,
#: the positions and residuals.
BYTES_PER_POSE = 6 * 3 * 33 * 8
#: Huber's constant: the robust losses treat residuals beyond 1.345 s as outliers.
_HUBER = 1.345


class CalibrationError(MeasurementError):
    """Data that cannot be calibrated (too few, alike, unreachable) or a fit that failed."""


class Fit(NamedTuple):
    q: np.ndarray          # (33,) the identified parameters (fixed ones at nominal)
    residuals: np.ndarray  # (m,) predicted - measured, robot's unit
    jacobian: np.ndarray   # (m, p) scaled, at the solution
    nfev: int
    status: int


def _model(nominal: rb.Robot, data: Measurements, cols, scaling):
    """fun, jac of the scaled residuals over the identified columns ``cols``."""
    q0 = nominal.vector()
    s = scaling.factors[cols]
    L = scaling.length
    y = data.values[data.measured]
    rows_pose = np.repeat(np.arange(data.n_poses), data.measured.sum(axis=1))
    cache: dict = {}

    def evaluate(x):
        key = x.tobytes()
        if cache.get("key") != key:
            interrupt.check()  # a safe point at each new evaluation of the fit
            q = q0.copy()
            q[cols] += x * s
            try:
                robot = rb.Robot.from_vector(q, unit=nominal.unit, frame=nominal.frame)
                P, ok = rb.fk(robot, data.theta, invalid="nan", backend="numpy")
            except DeltaError:
                robot, P, ok = None, None, np.zeros(data.n_poses, dtype=bool)
            cache.update(key=key, robot=robot, P=P, ok=ok)
        return cache["robot"], cache["P"], cache["ok"]

    def fun(x):
        robot, P, ok = evaluate(x)
        if robot is None:
            return np.full(len(y), _BAD)
        r = (P[data.measured] - y) / L
        return np.where(ok[rows_pose], r, _BAD)

    def jac(x):
        robot, P, ok = evaluate(x)
        J = np.zeros((len(y), len(cols)))
        if robot is None or not ok.any():
            return J
        S = np.zeros((data.n_poses, 3, rb.N_PARAMETERS))
        try:
            S[ok] = rb.pose_sensitivity(robot, data.theta[ok], points=P[ok])
        except SingularityError:
            return J
        return S[data.measured][:, cols] * s / L

    return fun, jac, evaluate


def fit_parameters(nominal: rb.Robot, data: Measurements, identified, *, loss: str = "linear",
                   f_scale: float | None = None, max_nfev: int = MAX_NFEV, prior_std=None,
                   noise: float | None = None) -> Fit:
    """The least-squares fit of ``data`` over the parameters ``identified`` (33,) bool,
    the others fixed at ``nominal``'s (see the module).  ``f_scale`` (robot's unit) for the
    robust losses.  With ``prior_std`` (33,) (robot's unit, radians) the deviations from
    nominal enter as prior observations of zero with those standard deviations, beside
    the data's residuals of standard deviation ``noise`` (required then): the maximum a
    posteriori estimate.  Raises :class:`CalibrationError` when the fit does not converge."""
    if loss not in LOSSES:
        raise CalibrationError(f"loss = {loss!r}: choose one of {', '.join(LOSSES)}")
    scaling = scaling_of(nominal)
    cols = np.flatnonzero(identified)
    fun, jac, evaluate = _model(nominal, data, cols, scaling)
    x0 = np.zeros(len(cols))
    nfev = 0
    if prior_std is not None:
        if loss != "linear":
            raise CalibrationError("a prior (tolerances) goes with the plain squared loss, not "
                                   f"loss = {loss!r}")
        w_data = scaling.length / float(noise)
        w_prior = scaling.factors[cols] / np.asarray(prior_std, float)[cols]
        data_fun, data_jac = fun, jac

        def fun(x):  # noqa: F811 (the data's residuals and the prior's, weighted)
            return np.concatenate([data_fun(x) * w_data, x * w_prior])

        def jac(x):  # noqa: F811
            return np.vstack([data_jac(x) * w_data, np.diag(w_prior)])
    if loss != "linear" and f_scale is None:
        first = _solve(fun, jac, x0, "linear", 1.0, max_nfev, data)
        nfev += first.nfev
        spread = _robust_spread(first.fun)
        f_scaled = _HUBER * max(spread, 1e-15)
        x0 = first.x
    else:
        f_scaled = 1.0 if f_scale is None else float(f_scale) / scaling.length
    res = _solve(fun, jac, x0, loss, f_scaled, max_nfev, data)
    nfev += res.nfev
    robot, P, ok = evaluate(res.x)
    if robot is None or not ok.all():
        k = int(np.argmax(~ok))
        raise CalibrationError(f"{data.where(data.rows[k])}: the fitted robot cannot reach this pose; "
                               "the fit does not converge to a robot that explains the data")
    r = P[data.measured] - data.values[data.measured]
    q = nominal.vector()
    q[cols] += res.x * scaling.factors[cols]
    return Fit(q, r, jac(res.x)[:len(r)] if prior_std is None else jac(res.x), nfev, int(res.status))


def _solve(fun, jac, x0, loss, f_scale, max_nfev, data):
    try:
        res = optimize.least_squares(fun, x0, jac=jac, method="trf", loss=loss, f_scale=f_scale,
                                     xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=max_nfev)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise CalibrationError(f"{data.source}: the least-squares fit failed ({exc})") from None
    if res.status <= 0 or not np.all(np.isfinite(res.x)):
        raise CalibrationError(f"{data.source}: the least-squares fit did not converge in {res.nfev} "
                               f"evaluations ({res.message}); check that the nominal robot is the "
                               "one measured and that the angles are the commanded ones")
    return res


def _robust_spread(r) -> float:
    r = np.asarray(r, float)
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def _covariance(fit: Fit, identified, scaling, loss, noise=None) -> tuple[np.ndarray, float]:
    """(33, 33) covariance of the parameters (zeros for the fixed ones) and the residual
    standard deviation s (robot's unit); with a prior (``noise`` given, the fit's Jacobian
    weighted and stacked with the prior's rows) the posterior covariance."""
    cols = np.flatnonzero(identified)
    f = scaling.factors[cols]
    if noise is not None:
        _, sv, Vt = np.linalg.svd(fit.jacobian, full_matrices=False)
        cov = np.zeros((rb.N_PARAMETERS, rb.N_PARAMETERS))
        cov[np.ix_(cols, cols)] = ((Vt.T / sv**2) @ Vt) * np.outer(f, f)
        return cov, float(noise)
    m, p = fit.jacobian.shape
    if loss == "linear":
        s = math.sqrt(float(fit.residuals @ fit.residuals) / (m - p))
    else:
        s = _robust_spread(fit.residuals)
    _, sv, Vt = np.linalg.svd(fit.jacobian, full_matrices=False)
    inv = (Vt.T / sv**2) @ Vt  # (J^T J)^-1 in scaled parameter units
    cov = np.zeros((rb.N_PARAMETERS, rb.N_PARAMETERS))
    cov[np.ix_(cols, cols)] = (s / scaling.length) ** 2 * inv * np.outer(f, f)
    return cov, s


def predict_errors(robot: rb.Robot, data: Measurements) -> np.ndarray:
    """Predicted minus measured coordinates (m,) of ``robot`` at ``data``'s poses; raises
    :class:`CalibrationError` naming a pose the robot cannot reach."""
    P, ok = rb.fk(robot, data.theta, invalid="nan", backend="numpy")
    if not ok.all():
        k = int(np.argmax(~ok))
        raise CalibrationError(f"{data.where(data.rows[k])}: the robot cannot reach the commanded "
                               f"angles {', '.join(f'{math.degrees(t):.6g}' for t in data.theta[k])} "
                               "degrees (its legs cannot close)")
    return P[data.measured] - data.values[data.measured]


def _summary(r: np.ndarray) -> tuple[float, float]:
    return float(np.sqrt(np.mean(r * r))), float(np.max(np.abs(r)))


def cross_validate(nominal: rb.Robot, data: Measurements, identified, folds: int, *, seed=0,
                   loss: str = "linear", f_scale: float | None = None, prior_std=None,
                   noise: float | None = None, progress=None) -> dict:
    """K-fold validation (see the module): ``{"folds", "seed", "rms", "max", "fold_rms",
    "fold_max", "fold_poses"}``, errors in the robot's unit."""
    n = data.n_poses
    if not (2 <= folds <= n):
        raise CalibrationError(f"--folds {folds}: between 2 and the number of poses ({n}) "
                               "(or 0 for no validation)")
    p = int(np.sum(identified))
    parts = np.array_split(np.random.default_rng(seed).permutation(n), folds)
    held, fold_rms, fold_max, fold_poses = [], [], [], []
    for k, part in enumerate(parts):
        interrupt.check()
        train = np.setdiff1d(np.arange(n), part)
        sub = data.subset(train)
        if sub.n_values <= p:
            raise CalibrationError(f"{data.source}: too few poses for {folds}-fold validation: a "
                                   f"training fold measures {sub.n_values} coordinates for {p} "
                                   f"identified parameters; use fewer folds or more poses")
        fit = fit_parameters(nominal, sub, identified, loss=loss, f_scale=f_scale,
                             prior_std=prior_std, noise=noise)
        robot = rb.Robot.from_vector(fit.q, unit=nominal.unit, frame=nominal.frame)
        r = predict_errors(robot, data.subset(np.sort(part)))
        held.append(r)
        a, b = _summary(r)
        fold_rms.append(a)
        fold_max.append(b)
        fold_poses.append(len(part))
        if progress is not None:
            progress("validation fold", k + 1, folds)
    rms, mx = _summary(np.concatenate(held))
    return {"folds": int(folds), "seed": seed, "rms": rms, "max": mx, "fold_rms": fold_rms,
            "fold_max": fold_max, "fold_poses": fold_poses}


class Calibration(NamedTuple):
    """The result of :func:`calibrate`.

    ``robot`` the identified robot; ``nominal`` the robot it started from;
    ``identifiability`` (rank, fixed parameters, O1-O4, unseen combinations); ``std``
    (33,) standard errors (NaN for the fixed parameters; radians for angles);
    ``covariance`` (33, 33); ``residual_std`` s; ``rms_before``, ``max_before`` (the
    nominal robot), ``rms_after``, ``max_after`` (the identified one) over the measured
    coordinates; ``validation`` (dict, or None with folds = 0); ``loss``; ``nfev``;
    ``residuals`` (m,) after."""

    robot: rb.Robot
    nominal: rb.Robot
    identifiability: Identifiability
    std: np.ndarray
    covariance: np.ndarray
    residual_std: float
    rms_before: float
    max_before: float
    rms_after: float
    max_after: float
    validation: dict | None
    loss: str
    nfev: int
    residuals: np.ndarray
    n_poses: int
    n_values: int
    with_prior: bool = False

    def parameters(self) -> list[dict]:
        """The 33 parameters as the report lists them: ``name`` (the robot file's key,
        angles in degrees), ``leg``, ``nominal``, ``value``, ``std`` (None when fixed),
        ``identified``."""
        out = []
        q0, q = self.nominal.vector(), self.robot.vector()
        for j, full in enumerate(rb.NAMES):
            p, leg = full.rsplit("_", 1)
            conv = rb.degrees if p in rb.ANGLES else float
            ident = bool(self.identifiability.identified[j])
            std = (math.degrees if p in rb.ANGLES else float)(self.std[j]) if ident else None
            out.append({"name": rb.KEYS[p], "leg": int(leg), "nominal": conv(float(q0[j])),
                        "value": conv(float(q[j])), "std": std, "identified": ident})
        return out

    def report(self) -> dict:
        """The report of ``deltalib calibrate --json`` (keys as the command documents)."""
        ident = self.identifiability
        unit = self.nominal.unit
        return {
            "rank": ident.rank,
            "n_parameters": rb.N_PARAMETERS,
            "parameters": self.parameters(),
            "rms_before": self.rms_before, "rms_after": self.rms_after,
            "max_before": self.max_before, "max_after": self.max_after,
            "condition_number": ident.condition_number,
            "observability": dict(ident.observability),
            "validation": self.validation,
            "unidentifiable": list(ident.unidentifiable),
            "fixed": ident.fixed,
            "n_poses": self.n_poses, "n_values": self.n_values,
            "residual_std": self.residual_std,
            "loss": self.loss,
            "prior": self.with_prior,
            "scaling": ident.scaling.as_dict(unit),
            "rank_tolerance": ident.rtol,
            "unit": unit,
        }


def _check_radians(nominal: rb.Robot, data: Measurements) -> None:
    """Refuse angles that are radians written where degrees belong (see the module)."""
    given = np.rad2deg(data.theta)  # the numbers as the file gives them
    if np.max(np.abs(given)) > math.pi / 2:
        return
    P_deg, ok_deg = rb.fk(nominal, data.theta, invalid="nan", backend="numpy")
    P_rad, ok_rad = rb.fk(nominal, given, invalid="nan", backend="numpy")
    if not ok_rad.all():
        return
    y = data.values
    r_rad = (P_rad - y)[data.measured]
    rms_rad = float(np.sqrt(np.mean(r_rad ** 2)))
    both = ok_deg[:, None] & data.measured
    rms_deg = float(np.sqrt(np.mean((P_deg - y)[both] ** 2))) if both.any() else math.inf
    if not ok_deg.all() or rms_rad * 10.0 < rms_deg:
        raise CalibrationError(
            f"{data.source}, columns theta1_deg, theta2_deg, theta3_deg: the angles look like "
            f"radians: all are within +-{math.pi / 2:.4g} and the measured positions fit them read "
            f"as radians (rms {rms_rad:.3g}) far better than read as degrees (rms {rms_deg:.3g}); "
            "give the angles in degrees")


def _check_spread(nominal: rb.Robot, data: Measurements, L: float) -> None:
    P, ok = rb.fk(nominal, data.theta, invalid="nan", backend="numpy")
    if not ok.all():
        k = int(np.argmax(~ok))
        raise CalibrationError(f"{data.where(data.rows[k])}: the nominal robot cannot reach the "
                               f"commanded angles {', '.join(f'{math.degrees(t):.6g}' for t in data.theta[k])} "
                               "degrees (its legs cannot close)")
    span = float(np.max(P.max(axis=0) - P.min(axis=0)))
    if span < ALIKE_FRACTION * L:
        raise CalibrationError(f"{data.source}: the poses are all alike: their positions span "
                               f"{span:.3g}, less than {ALIKE_FRACTION:g} of the robot's size "
                               f"{L:.6g}; spread them over the workspace (deltalib calibrate --plan N)")


def tolerance_prior(tol_length: float, tol_angle_rad: float, tol_theta0_rad: float) -> np.ndarray:
    """Prior standard deviations (33,) of the deviations of a robot built within tolerances
    (as :func:`deltalib.calibration.built_robot` draws them: lengths uniform within
    +-``tol_length``, joint angles and axis tilts within +-``tol_angle_rad``, zero offsets
    within +-``tol_theta0_rad``): half-width / sqrt(3), the standard deviation of a uniform
    distribution."""
    half = []
    for name in rb.NAMES:
        p = name.rsplit("_", 1)[0]
        half.append(tol_theta0_rad if p == "theta0" else tol_angle_rad if p in rb.ANGLES
                    else tol_length)
    half = np.array(half, float)
    if not np.all(np.isfinite(half)) or np.any(half <= 0):
        raise CalibrationError(f"tolerances ({tol_length!r}, {tol_angle_rad!r}, {tol_theta0_rad!r}) "
                               "must be positive numbers")
    return half / math.sqrt(3.0)


def calibrate(nominal: rb.Robot, data: Measurements, *, loss: str = "linear",
              folds: int = DEFAULT_FOLDS, seed=0, rtol: float = RANK_RTOL,
              f_scale: float | None = None, prior_std=None, noise: float | None = None,
              progress=None) -> Calibration:
    """Identify the robot that ``data`` measured, starting from ``nominal`` (see the
    module).  ``folds`` 0 skips the validation.

    With ``prior_std`` (33,) (:func:`tolerance_prior`: the tolerances the robot was built
    to) the fit is the maximum a posteriori estimate: least squares on the data's
    residuals (weight 1 / ``noise``) and on the deviations from nominal (weight 1 /
    prior_std), so that what the data barely see stays near nominal within its tolerance
    instead of following the noise; ``noise`` (the instrument's standard deviation per
    coordinate, the robot's unit) is estimated by the plain fit when not given, and the
    standard errors are the posterior's.  ``progress(stage, i, n)`` is told of each
    validation fold."""
    nominal = rb.as_robot(nominal)
    if loss not in LOSSES:
        raise CalibrationError(f"loss = {loss!r}: choose one of {', '.join(LOSSES)}")
    if not isinstance(folds, (int, np.integer)) or folds < 0 or folds == 1:
        raise CalibrationError(f"folds = {folds!r}: 0 (no validation) or at least 2")
    if f_scale is not None and not (math.isfinite(f_scale) and f_scale > 0):
        raise CalibrationError(f"f_scale = {f_scale!r} must be a positive length")
    if noise is not None and not (math.isfinite(noise) and noise > 0):
        raise CalibrationError(f"noise = {noise!r} must be a positive length")
    if prior_std is not None:
        prior_std = np.asarray(prior_std, float)
        if prior_std.shape != (rb.N_PARAMETERS,) or not np.all(np.isfinite(prior_std)) \
                or np.any(prior_std <= 0):
            raise CalibrationError(f"prior_std must be {rb.N_PARAMETERS} positive numbers")
        if loss != "linear":
            raise CalibrationError(f"a prior (tolerances) goes with the plain squared loss, not "
                                   f"loss = {loss!r}")
    budget.check(f"a calibration of {data.n_poses:,} poses", data.n_poses * BYTES_PER_POSE,
                 "fewer poses")
    scaling = scaling_of(nominal)
    _check_radians(nominal, data)
    _check_spread(nominal, data, scaling.length)
    ident = identifiability(nominal, data, rtol=rtol)
    m, p = data.n_values, ident.rank
    if m <= p and (prior_std is None or noise is None):
        raise CalibrationError(f"{data.source}: too few poses: {data.n_poses} poses measure {m} "
                               f"coordinates, not more than the {p} parameter combinations they "
                               "identify; measure more poses (each adds as many coordinates as it "
                               "measures)")
    before = predict_errors(nominal, data)
    nfev = 0
    if prior_std is not None and noise is None:
        plain = fit_parameters(nominal, data, ident.identified, max_nfev=4 * MAX_NFEV)
        noise = math.sqrt(float(plain.residuals @ plain.residuals) / (m - p))
        noise = max(noise, 1e-12 * scaling.length)
        nfev += plain.nfev
    fit = fit_parameters(nominal, data, ident.identified, loss=loss, f_scale=f_scale,
                         prior_std=prior_std, noise=noise)
    nfev += fit.nfev
    robot = rb.Robot.from_vector(fit.q, unit=nominal.unit, frame=nominal.frame)
    cov, s = _covariance(fit, ident.identified, scaling, loss,
                         noise=noise if prior_std is not None else None)
    std = np.where(ident.identified, np.sqrt(np.diag(cov)), np.nan)
    validation = None
    if folds:
        validation = cross_validate(nominal, data, ident.identified, folds, seed=seed, loss=loss,
                                    f_scale=f_scale, prior_std=prior_std, noise=noise,
                                    progress=progress)
    rb_, mb = _summary(before)
    ra, ma = _summary(fit.residuals)
    return Calibration(robot, nominal, ident, std, cov, s, rb_, mb, ra, ma, validation, loss,
                       nfev, fit.residuals, data.n_poses, m, prior_std is not None)
