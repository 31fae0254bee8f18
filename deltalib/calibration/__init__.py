"""Calibration: measure the built robot, identify what it really is, and plan the poses.

The controller of a Delta computes with its nominal robot; the robot as built differs
(:mod:`deltalib.robot`: 11 parameters a leg).  Calibration measures the effector at
commanded poses and identifies the parameters that explain the measurements:

* :mod:`~deltalib.calibration.measurements`: measurement files (CSV: the commanded angles,
  the measured x, y, z, a cell left empty for a coordinate not measured), read with one
  line naming the file, the row and the column for anything wrong;
* :mod:`~deltalib.calibration.identify`: what the data can identify, from the scaled
  identification Jacobian (rank, parameters fixed at nominal, the observability indices
  O1-O4, the unseen combinations in words);
* :mod:`~deltalib.calibration.fit`: :func:`calibrate`, nonlinear least squares with
  standard errors and k-fold validation;
* :mod:`~deltalib.calibration.plan`: which poses to measure (:func:`plan`, an exchange
  algorithm maximising an observability index over candidates in the usable workspace);
* :mod:`~deltalib.calibration.simulate`: simulated instruments and built robots;
* :mod:`~deltalib.calibration.klipper`: Klipper's height-only delta calibration of rotary
  deltas, re-derived, as a peer to compare with.
"""

from .fit import (ALIKE_FRACTION, DEFAULT_FOLDS, LOSSES, Calibration, CalibrationError,
                  calibrate, cross_validate, fit_parameters, predict_errors, tolerance_prior)
from .identify import (INDICES, RANK_RTOL, Identifiability, Scaling, identifiability,
                       identification_jacobian, motion_vocabulary, observability, scaling_of)
from .measurements import (COLUMNS, MeasurementError, Measurements, in_thesis_frame,
                           measurements, measurements_csv, parse_measurements,
                           read_measurements, write_measurements)
from .simulate import built_robot, poses_in_box, probe_bed, simulate

__all__ = [
    "calibrate", "Calibration", "CalibrationError", "cross_validate", "fit_parameters",
    "predict_errors", "tolerance_prior", "LOSSES", "DEFAULT_FOLDS", "ALIKE_FRACTION",
    "identifiability", "Identifiability", "identification_jacobian", "observability",
    "scaling_of", "Scaling", "motion_vocabulary", "RANK_RTOL", "INDICES",
    "Measurements", "MeasurementError", "measurements", "read_measurements",
    "parse_measurements", "write_measurements", "measurements_csv", "in_thesis_frame", "COLUMNS",
    "simulate", "probe_bed", "built_robot", "poses_in_box",
]
