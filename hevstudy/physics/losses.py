"""Convex loss models of rotating machines: quadratic in power per speed, fitted from maps, Willans.

These are the dissipation functions ``f^omega(P)`` of the convex paper (eq. 5, 45, 46, 49): for a
machine at speed omega the loss is ``a0 + a1 P + a2 P^2`` with ``a2 >= 0`` (convex in P), and
the scaled machine of size ``s`` loses ``s f(P / s) = a0 s + a1 P + a2 P^2 / s`` (eq. 7).

References
----------
B. Egardt, N. Murgovski, M. Pourabdollah, L. Johannesson, "Electromobility studies based on
convex optimization", IEEE Control Systems Magazine, 2014 (the convex paper).
L. Guzzella, A. Sciarretta, Vehicle Propulsion Systems, 3rd ed., Springer, 2013 (Willans line).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class QuadraticLossMap:
    """Loss ``a0(w) + a1(w) P + a2(w) P^2`` of a nominal machine on a speed grid.

    Attributes
    ----------
    speed_grid_rad_s : strictly increasing speeds [rad/s], length M.
    a0_w : loss at zero power at each grid speed [W].
    a1 : linear coefficient [-].
    a2_per_w : quadratic coefficient, >= 0 [1/W].
    rms_error_w, max_error_w : fit error per grid speed when the map came from
        ``fit_quadratic_loss`` [W]; zeros otherwise.

    Between grid speeds the coefficients are interpolated linearly (convex paper, case study 1:
    "obtained for several discrete (gridded) values of the EM speed and linearly interpolated");
    outside the grid they are held at the end values. A linear interpolation of convex quadratics
    with nonnegative weights is again a convex quadratic, so convexity survives.
    """

    speed_grid_rad_s: np.ndarray
    a0_w: np.ndarray
    a1: np.ndarray
    a2_per_w: np.ndarray
    rms_error_w: np.ndarray | None = None
    max_error_w: np.ndarray | None = None

    def coefficients(self, speed_rad_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a0 [W], a1 [-], a2 [1/W]) at the given speeds, by linear interpolation."""
        return interpolate_coefficients(
            self.speed_grid_rad_s, self.a0_w, self.a1, self.a2_per_w, speed_rad_s
        )

    def loss_w(
        self, power_w: np.ndarray, speed_rad_s: np.ndarray, scale: float = 1.0
    ) -> np.ndarray:
        """Loss of a machine of size ``scale`` at ``power_w`` and ``speed_rad_s`` [W]."""
        a0, a1, a2 = self.coefficients(speed_rad_s)
        return quadratic_loss(power_w, a0, a1, a2, scale=scale)


def interpolate_coefficients(
    speed_grid_rad_s: np.ndarray,
    a0_w: np.ndarray,
    a1: np.ndarray,
    a2_per_w: np.ndarray,
    speed_rad_s: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Loss coefficients interpolated linearly on a speed grid, held outside [W, -, 1/W]."""
    grid = np.asarray(speed_grid_rad_s, dtype=float)
    w = np.asarray(speed_rad_s, dtype=float)
    if grid.ndim != 1 or grid.size == 0:
        raise ValueError("speed grid must be a non-empty 1-D array")
    if grid.size > 1 and np.any(np.diff(grid) <= 0):
        raise ValueError("speed grid must be strictly increasing")
    out = []
    for c in (a0_w, a1, a2_per_w):
        c = np.broadcast_to(np.asarray(c, dtype=float), grid.shape)
        out.append(np.interp(w, grid, c) if grid.size > 1 else np.full_like(w, c[0]))
    return out[0], out[1], out[2]


def quadratic_loss(
    power_w: np.ndarray,
    a0_w: np.ndarray | float,
    a1: np.ndarray | float,
    a2_per_w: np.ndarray | float,
    *,
    scale: float = 1.0,
) -> np.ndarray:
    """Perspective of a quadratic loss, ``s f(P/s) = a0 s + a1 P + a2 P^2 / s`` [W].

    Parameters
    ----------
    power_w : machine power (mechanical output for a motor, electrical output for a generator) [W].
    a0_w, a1, a2_per_w : coefficients of the nominal machine [W], [-], [1/W].
    scale : size factor s > 0 [-].

    Notes
    -----
    Eq. (7) with the quadratic loss (45)/(46) of the convex paper.
    """
    p = np.asarray(power_w, dtype=float)
    return a0_w * scale + a1 * p + a2_per_w * p * p / scale


def willans_line(power_out_w: np.ndarray, efficiency: float, loss0_w: float) -> np.ndarray:
    """Input power of a Willans machine, ``P_in = (P_out + P_0) / e`` [W].

    Parameters
    ----------
    power_out_w : output power [W].
    efficiency : Willans slope e (the "indicated" efficiency) [-], 0 < e <= 1.
    loss0_w : drag (friction) power at zero output [W].

    Notes
    -----
    Guzzella & Sciarretta (2013), ch. 3. As a quadratic loss ``P_in - P_out`` this is
    ``a0 = P_0 / e``, ``a1 = 1/e - 1``, ``a2 = 0``; see ``willans_coefficients``.
    """
    if not 0 < efficiency <= 1:
        raise ValueError("Willans efficiency must be in (0, 1]")
    return (np.asarray(power_out_w, dtype=float) + loss0_w) / efficiency


def willans_coefficients(efficiency: float, loss0_w: float) -> tuple[float, float, float]:
    """(a0 [W], a1 [-], a2 [1/W]) of the loss ``P_in - P_out`` of a Willans line."""
    return loss0_w / efficiency, 1.0 / efficiency - 1.0, 0.0


def loss_from_efficiency_map(
    speed_rad_s: np.ndarray, torque_nm: np.ndarray, efficiency: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Mechanical power and loss on a (speed x torque) efficiency map of an electric machine [W].

    Motoring (T > 0): ``P_e = P_m / eta``, loss ``P_m (1/eta - 1)``; generating (T < 0):
    ``P_e = eta P_m``, loss ``|P_m| (1 - eta)``. ``efficiency`` has shape (len(speed), len(torque)).
    """
    w = np.asarray(speed_rad_s, dtype=float)[:, None]
    t = np.asarray(torque_nm, dtype=float)[None, :]
    eta = np.asarray(efficiency, dtype=float)
    p_m = w * t
    with np.errstate(divide="ignore", invalid="ignore"):
        loss = np.where(p_m >= 0, p_m * (1.0 / eta - 1.0), -p_m * (1.0 - eta))
    return np.broadcast_to(p_m, eta.shape).copy(), loss


def fit_quadratic_loss(
    speed_rad_s: np.ndarray,
    torque_nm: np.ndarray,
    efficiency: np.ndarray,
    *,
    valid: np.ndarray | None = None,
) -> QuadraticLossMap:
    """Least-squares convex quadratic ``a0 + a1 P + a2 P^2`` of the loss at each map speed.

    Parameters
    ----------
    speed_rad_s : map speeds [rad/s], length M, strictly increasing.
    torque_nm : map torques [N m], length K (negative = generating).
    efficiency : machine efficiency [-], shape (M, K); NaN marks points outside the envelope.
    valid : optional boolean mask (M, K) of points to use.

    Returns
    -------
    QuadraticLossMap with the RMS and maximum absolute fit error per speed [W].

    Notes
    -----
    Per speed, ordinary least squares on ``[1, P, P^2]``; if that gives ``a2 < 0`` (not convex)
    the fit is redone with ``a2 = 0`` (the best convex fit then lies on that boundary, since the
    least-squares objective is a convex quadratic in the coefficients). Speeds with fewer than
    three valid points get a straight line through the available points (or zeros).
    """
    w = np.asarray(speed_rad_s, dtype=float)
    eta = np.asarray(efficiency, dtype=float)
    p_m, loss = loss_from_efficiency_map(w, torque_nm, eta)
    ok = np.isfinite(loss) & np.isfinite(eta) & (eta > 0)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    m = w.size
    a0 = np.zeros(m)
    a1 = np.zeros(m)
    a2 = np.zeros(m)
    rms = np.zeros(m)
    mx = np.zeros(m)
    for i in range(m):  # loop over map speeds (tens), not over time steps
        p = p_m[i, ok[i]]
        y = loss[i, ok[i]]
        if p.size == 0:
            continue
        if p.size >= 3 and np.ptp(p) > 0:
            A = np.column_stack([np.ones_like(p), p, p * p])
            c, *_ = np.linalg.lstsq(A, y, rcond=None)
            if c[2] < 0:
                c = np.append(np.linalg.lstsq(A[:, :2], y, rcond=None)[0], 0.0)
        elif p.size >= 2 and np.ptp(p) > 0:
            c = np.append(np.polyfit(p, y, 1)[::-1], 0.0)
        else:
            c = np.array([float(np.mean(y)), 0.0, 0.0])
        a0[i], a1[i], a2[i] = c
        err = c[0] + c[1] * p + c[2] * p * p - y
        rms[i] = float(np.sqrt(np.mean(err * err)))
        mx[i] = float(np.max(np.abs(err)))
    return QuadraticLossMap(w, a0, a1, a2, rms_error_w=rms, max_error_w=mx)


def power_limits_from_torque(
    speed_rad_s: np.ndarray, torque_max_nm: float, power_max_w: float
) -> np.ndarray:
    """Speed-dependent power limit of a machine, ``min(T_max w, P_max)`` [W] (eq. 9 envelope)."""
    w = np.abs(np.asarray(speed_rad_s, dtype=float))
    return np.minimum(torque_max_nm * w, power_max_w)


def quadrant_efficiency(
    power_w: npt.ArrayLike,
    a0_w: np.ndarray | float,
    a1: np.ndarray | float,
    a2_per_w: np.ndarray | float,
) -> np.ndarray:
    """Efficiency a quadratic loss implies at mechanical power ``power_w`` [-] (NaN at P = 0).

    Motoring (P > 0, electric in, mechanical out): ``P / (P + L(P))``; generating (P < 0,
    mechanical in, electric out): ``(|P| - L(P)) / |P|``, with ``L = a0 + a1 P + a2 P^2``.
    The linear term adds ``a1 |P|`` to the loss when motoring and takes it off when generating,
    so at equal |P| the two differ by ``2 a1 |P|`` of loss besides the even terms. Scale-free:
    a machine of size s at power s P has the nominal machine's efficiency at P (eq. 7).
    """
    p = np.asarray(power_w, dtype=float)
    loss = quadratic_loss(p, a0_w, a1, a2_per_w)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(p > 0, p / (p + loss), np.where(p < 0, (-p - loss) / -p, np.nan))


def minimum_loss(
    p_lo_w: npt.ArrayLike,
    p_hi_w: npt.ArrayLike,
    a0_w: np.ndarray | float,
    a1: np.ndarray | float,
    a2_per_w: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray]:
    """Smallest loss ``a0 + a1 P + a2 P^2`` over ``P`` in [p_lo, p_hi] and where it is [W, W].

    The quadratic is convex (a2 >= 0): its minimum is at the vertex ``-a1 / (2 a2)`` clipped
    to the interval (an end when a2 = 0). A negative value is a loss model that creates energy
    there.
    """
    lo = np.asarray(p_lo_w, dtype=float)
    hi = np.asarray(p_hi_w, dtype=float)
    a1 = np.asarray(a1, dtype=float)
    a2 = np.asarray(a2_per_w, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(
            a2 > 0, -a1 / (2.0 * np.where(a2 > 0, a2, 1.0)), np.where(a1 > 0, -np.inf, np.inf)
        )
    p = np.clip(vertex, lo, hi)
    return quadratic_loss(p, a0_w, a1, a2), p


def no_load_loss_where_turning(
    a0_w: np.ndarray, speed_start_rad_s: np.ndarray, speed_end_rad_s: np.ndarray
) -> np.ndarray:
    """The no-load loss ``a0`` of a quadratic loss per interval, 0 where the machine does not
    turn (zero speed at both ends of the interval) [W].

    A machine at zero speed and zero torque loses nothing: iron and friction losses need
    rotation, and a drivetrain that stands still (a vehicle stopped or parked) is switched
    off. Where it stands still with torque (holding on a grade) the quadratic term still
    charges the copper loss.
    """
    a0 = np.asarray(a0_w, dtype=float)
    still = (np.asarray(speed_start_rad_s) == 0.0) & (np.asarray(speed_end_rad_s) == 0.0)
    return np.where(still, 0.0, a0)
