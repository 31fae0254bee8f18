"""The thesis's case study as data: every number of Ghazi (2018), chapter 6, defined once.

The design defaults (:class:`deltalib.config.DesignConfig`), the command line, the book
and the tests all read these names; nothing else in the package types them again.
Lengths in cm, angles in degrees (as the thesis prints them).

* :data:`TARGETS` (Table 6-1): accuracy targets dx, dy, dz over W_P.
* :data:`BOX` (Table 6-2): edge lengths of the prescribed workspace W_P.
* :data:`GRID`: points of the grid of W_P along x, y, z (256,000, section 6.1).
* :data:`GA` (Table 6-3): the genetic algorithm's settings.
* :data:`SIDE_CONSTRAINTS` (section 6.1, text): bounds of a, b, R, r.
* :data:`APPENDIX_LB`, :data:`APPENDIX_UB`: the bounds of the Appendix GA script.
* :data:`EPS_INTERVAL_DEG` (section 6.2): Brent's search interval for eps.
* :data:`TABLE_6_4`: the printed Pareto set, rows (four numbers, (eta_s^W, kappa_s^W)).
* :data:`SELECTED` (section 6.3): the selected design, first row of Table 6-4, read as
  [a b R r]; :data:`EPS_D_DEG`: its printed allowable actuator error.
* :data:`SECONDS` (section 6.4): the printed time of the whole cascade.
"""

from __future__ import annotations

__all__ = [
    "TARGETS", "BOX", "GRID", "GA", "SIDE_CONSTRAINTS", "APPENDIX_LB", "APPENDIX_UB",
    "EPS_INTERVAL_DEG", "TABLE_6_4", "SELECTED", "EPS_D_DEG", "SECONDS",
]

#: Table 6-1, cm: the largest allowed errors (dx, dy, dz) over W_P.
TARGETS = (0.175, 0.175, 0.200)
#: Table 6-2, cm: edge lengths (LX, LY, LZ) of the prescribed workspace W_P.
BOX = (40.0, 40.0, 30.0)
#: Section 6.1: grid of W_P, 80 x 80 x 40 = 256,000 points.
GRID = (80, 80, 40)
#: Table 6-3: settings of the genetic algorithm.
GA = {"generations": 400, "population": 20, "crossover": 0.8, "mutation": 0.08,
      "function_tolerance": 1e-6, "constraint_tolerance": 1e-3}
#: Section 6.1 (text), cm: side constraints [lower, upper] of a, b, R, r.
SIDE_CONSTRAINTS = {"a": (5.0, 45.0), "b": (55.0, 95.0), "R": (10.0, 20.0), "r": (5.0, 10.0)}
#: Bounds ``lb`` and ``ub`` of the Appendix GA script over x0 = [a, b, f, e], cm.
APPENDIX_LB = (20.0, 60.0, 10.0, 5.0)
APPENDIX_UB = (40.0, 80.0, 20.0, 10.0)
#: Section 6.2, degrees: the interval [eps_lo, eps_hi] in which Brent's method looks for eps_d.
EPS_INTERVAL_DEG = (0.001, 0.5)
#: Table 6-4 as printed: the four numbers of each design row, then (eta_s^W, kappa_s^W).
#: The header says [a b r R]; whether the columns really are in that order is a question
#: the case-study chapter answers (they follow [a b R r]).
TABLE_6_4 = (
    ((39.9863, 79.9235, 10.0166, 9.9834), (0.0015, 0.5367)),
    ((39.9528, 60.9077, 19.6304, 6.4430), (0.0102, 0.1285)),
    ((39.9621, 60.0559, 19.6299, 5.2806), (0.0130, 0.1076)),
    ((39.7645, 70.0246, 15.5703, 7.6932), (0.0030, 0.3329)),
    ((39.3381, 75.0214, 16.4232, 8.1021), (0.0023, 0.4156)),
    ((39.8283, 68.3081, 14.8011, 8.8470), (0.0031, 0.3168)),
    ((39.9505, 65.8469, 12.2295, 6.9868), (0.0036, 0.2744)),
    ((39.4875, 72.1708, 17.9983, 7.6703), (0.0028, 0.3569)),
)
#: Section 6.3: the selected design (first row of Table 6-4, [a b R r]), cm.
SELECTED = TABLE_6_4[0][0]
#: Section 6.3: the allowable actuator error printed for the selected design, degrees.
EPS_D_DEG = 0.1309
#: Section 6.4: time of the whole cascade, seconds (2.30 GHz quad-core Core i5, 12 GB RAM).
SECONDS = 240.0
