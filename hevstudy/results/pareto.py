"""Pareto dominance on result records (minimise every objective)."""

from __future__ import annotations

import numpy as np

#: two values of an objective closer than this share of its largest magnitude among the points
#: are a tie: each solve is accurate to about 1e-6 relative (solver tolerances, the threshold
#: search), so a point "dominated" by 2e-5 EUR/100 km of 7 EUR/100 km (3e-6) is not dominated
PARETO_REL_TOL = 1e-4


def pareto_mask(points: np.ndarray, rel_tol: float = PARETO_REL_TOL) -> np.ndarray:
    """True for the non-dominated rows of ``points`` (n x k), all objectives minimised.

    A point is dominated when another is no worse in every objective and better in at least
    one, both up to a tolerance: per objective ``rel_tol`` times the largest magnitude of that
    objective among the points (``rel_tol=0`` is exact dominance). Duplicates, and points
    that differ by less than the tolerance, of a non-dominated point are all non-dominated.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2:
        raise ValueError("points must be a 2-D array (n points x k objectives)")
    n = p.shape[0]
    tol = rel_tol * (np.max(np.abs(p), axis=0) if n else np.zeros(p.shape[1]))
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        no_worse = np.all(p <= p[i] + tol, axis=1)
        better = np.any(p < p[i] - tol, axis=1)
        if np.any(no_worse & better):
            keep[i] = False
    return keep
