"""How well a fitted loss model follows the efficiency map it was fitted to, point by point.

An ``efficiency_map`` loss model is not solved as given: it is fitted to a convex model per
speed (``physics.losses``). This module evaluates the fitted model at every point of the map
and says where it departs from the data: the loss error [W] and the efficiency it claims
beyond the map's [-], the direction that makes a design look better than its data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hevstudy.physics.losses import QuadraticLossMap, loss_from_efficiency_map

#: a fitted model that rates the machine better than its map by more than this much efficiency
#: [-] at some map point (0.5 percentage points) is warned; issue 23's acceptance figure for a
#: flat-efficiency map ("within 0.5 points of the map's")
OVERRATE_TOLERANCE = 0.005


@dataclass(frozen=True)
class FitReport:
    """The fitted model against its map at every map point (arrays of shape (M, K): speeds x
    torques as the map gives them).

    Attributes
    ----------
    speed_rad_s, torque_nm : the map's grid [rad/s], [N m].
    power_w : mechanical power ``w T`` at each point [W].
    map_efficiency, model_efficiency : [-]; NaN where excluded (zero mechanical power, or no
        map value). Motoring ``P / (P + L)``, generating ``(|P| - L) / |P|``.
    map_loss_w, model_loss_w : the loss the map implies (``loss_from_efficiency_map``) and the
        model's (``QuadraticLossMap.loss_w`` at scale 1) [W].
    overestimate : ``model_efficiency - map_efficiency`` [-] (positive: the model rates the
        machine better than its data), NaN where excluded.
    zero_power : points at zero mechanical power (a 0 rpm row, a zero-torque column): the
        map's efficiency there implies no loss, so they are left out of the loss error and
        the efficiencies and listed with the model's loss.
    rms_error_w, max_error_w : RMS and largest |model - map| loss over the other points [W]
        (0 when there are none); ``max_error_at`` its (speed, torque) indices or None.
    max_overestimate : the largest ``overestimate`` [-] (negative when the model under-rates
        the machine everywhere; NaN without points); ``overestimate_at`` its indices or None.
    best_model, best_map : the best efficiency of the model and of the map over the points
        [-], ``best_model_at``, ``best_map_at`` their indices.
    best_between : the model's best efficiency on the map's grid refined by the mid-points
        between adjacent speeds and torques, inside the map's data [-] (NaN without such
        points), ``best_between_at`` its (speed [rad/s], torque [N m]): the model between the
        map's points, where a fit can peak above anything the map gives.
    standstill_zero_loss : indices of the speed rows at 0 rad/s with some nonzero torque where
        the model loses nothing (< 1 mW): torque at standstill costs nothing in the model, and
        the loss coefficients interpolated towards that row fall towards zero.
    tolerance : the over-estimate that is warned [-].
    """

    speed_rad_s: np.ndarray
    torque_nm: np.ndarray
    power_w: np.ndarray
    map_efficiency: np.ndarray
    model_efficiency: np.ndarray
    map_loss_w: np.ndarray
    model_loss_w: np.ndarray
    overestimate: np.ndarray
    zero_power: np.ndarray
    rms_error_w: float
    max_error_w: float
    max_error_at: tuple[int, int] | None
    max_overestimate: float
    overestimate_at: tuple[int, int] | None
    best_model: float
    best_model_at: tuple[int, int] | None
    best_map: float
    best_map_at: tuple[int, int] | None
    best_between: float
    best_between_at: tuple[float, float] | None
    standstill_zero_loss: tuple[int, ...]
    tolerance: float

    @property
    def over_tolerance(self) -> np.ndarray:
        """Points where the model rates the machine better than its map beyond ``tolerance``."""
        with np.errstate(invalid="ignore"):
            return np.nan_to_num(self.overestimate, nan=-np.inf) > self.tolerance

    @property
    def overrates(self) -> bool:
        """True when some point is over the tolerance."""
        return bool(np.any(self.over_tolerance))


def model_loss_w(
    fitted: QuadraticLossMap, power_w: np.ndarray, speed_rad_s: np.ndarray
) -> np.ndarray:
    """``fitted.loss_w`` at scale 1 on a grid of points, asked point by point as 1-D arrays
    (the shape every loss model takes) [W]."""
    p = np.asarray(power_w, dtype=float)
    w = np.broadcast_to(np.asarray(speed_rad_s, dtype=float), p.shape)
    return np.asarray(fitted.loss_w(p.ravel(), w.ravel()), dtype=float).reshape(p.shape)


def _argmax(x: np.ndarray) -> tuple[int, int] | None:
    if not np.any(np.isfinite(x)):
        return None
    k = np.unravel_index(int(np.nanargmax(x)), x.shape)
    return int(k[0]), int(k[1])


def machine_efficiency(power_w: np.ndarray, loss_w: np.ndarray) -> np.ndarray:
    """Efficiency of a machine at mechanical power ``power_w`` with loss ``loss_w`` [-], NaN at
    zero power: motoring (P > 0) ``P / (P + L)``, generating (P < 0) ``(|P| - L) / |P|``."""
    p = np.asarray(power_w, dtype=float)
    loss = np.asarray(loss_w, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(p > 0, p / (p + loss), np.where(p < 0, (-p - loss) / -p, np.nan))


def _refined(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``x`` with the mid-points between its neighbours, and for each the indices of the two
    points of ``x`` it lies between (the same twice for a point of ``x``)."""
    k = np.arange(2 * x.size - 1)
    lo, hi = k // 2, (k + 1) // 2
    return 0.5 * (x[lo] + x[hi]), lo, hi


def _best_between(
    w: np.ndarray, t: np.ndarray, data: np.ndarray, fitted: QuadraticLossMap
) -> tuple[float, tuple[float, float] | None]:
    """The model's best efficiency on the refined grid (``_refined``) where the map points
    around a refined point are all data, and where it is [-, (rad/s, N m)]."""
    wr, wlo, whi = _refined(w)
    tr, tlo, thi = _refined(t)
    inside = data[wlo][:, tlo] & data[whi][:, tlo] & data[wlo][:, thi] & data[whi][:, thi]
    p = wr[:, None] * tr[None, :]
    loss = model_loss_w(fitted, p, wr[:, None])
    eff = np.where(inside & (p != 0.0), machine_efficiency(p, loss), np.nan)
    k = _argmax(eff)
    if k is None:
        return float("nan"), None
    return float(eff[k]), (float(wr[k[0]]), float(tr[k[1]]))


def fit_report(
    speed_rad_s: np.ndarray,
    torque_nm: np.ndarray,
    efficiency: np.ndarray,
    fitted: QuadraticLossMap,
    *,
    tolerance: float = OVERRATE_TOLERANCE,
) -> FitReport:
    """The fitted loss model ``fitted`` against its efficiency map at every map point.

    Parameters
    ----------
    speed_rad_s : map speeds [rad/s], length M.
    torque_nm : map torques [N m], length K (negative: generating), as the map gives them
        (a generating side the schema mirrors from motoring is not data and is not checked).
    efficiency : map efficiency [-], shape (M, K); NaN marks points outside the envelope.
    fitted : the model fitted to the map, evaluated by ``loss_w`` at scale 1.
    tolerance : the over-estimate that is warned [-].

    Notes
    -----
    Map loss from ``physics.losses.loss_from_efficiency_map``: motoring ``P (1/eta - 1)``,
    generating ``|P| (1 - eta)``. The model's efficiency at the same point from its loss ``L``
    by the same definitions (``machine_efficiency``), so ``overestimate`` is zero exactly where
    the model's loss is the map's. A map efficiency at zero power says nothing of a loss (the
    loss it implies is 0 whatever the efficiency): such points are listed, not scored.
    """
    w = np.asarray(speed_rad_s, dtype=float)
    t = np.asarray(torque_nm, dtype=float)
    eta = np.asarray(efficiency, dtype=float)
    p_m, map_loss = loss_from_efficiency_map(w, t, eta)
    model_loss = model_loss_w(fitted, p_m, w[:, None])
    data = np.isfinite(eta) & np.isfinite(map_loss) & (eta > 0)
    zero = data & (p_m == 0.0)
    scored = data & ~zero
    err = np.where(scored, model_loss - map_loss, np.nan)
    if np.any(scored):
        rms = float(np.sqrt(np.nanmean(err * err)))
        max_at = _argmax(np.abs(err))
        mx = float(np.abs(err[max_at])) if max_at is not None else 0.0
    else:
        rms, mx, max_at = 0.0, 0.0, None
    map_eff = np.where(scored, eta, np.nan)
    model_eff = np.where(scored, machine_efficiency(p_m, model_loss), np.nan)
    over = model_eff - map_eff
    over_at = _argmax(over)
    best_model_at = _argmax(model_eff)
    best_map_at = _argmax(map_eff)
    between, between_at = _best_between(w, t, data, fitted)
    still = tuple(
        int(i)
        for i in np.flatnonzero(w == 0.0)
        if np.any(data[i] & (t != 0.0)) and np.all(np.abs(model_loss[i][data[i]]) < 1e-3)
    )
    return FitReport(
        speed_rad_s=w,
        torque_nm=t,
        power_w=p_m,
        map_efficiency=map_eff,
        model_efficiency=model_eff,
        map_loss_w=map_loss,
        model_loss_w=model_loss,
        overestimate=over,
        zero_power=zero,
        rms_error_w=rms,
        max_error_w=mx,
        max_error_at=max_at,
        max_overestimate=float(over[over_at]) if over_at is not None else float("nan"),
        overestimate_at=over_at,
        best_model=float(model_eff[best_model_at]) if best_model_at is not None else float("nan"),
        best_model_at=best_model_at,
        best_map=float(map_eff[best_map_at]) if best_map_at is not None else float("nan"),
        best_map_at=best_map_at,
        best_between=between,
        best_between_at=between_at,
        standstill_zero_loss=still,
        tolerance=float(tolerance),
    )


__all__ = ["OVERRATE_TOLERANCE", "FitReport", "fit_report", "machine_efficiency"]
