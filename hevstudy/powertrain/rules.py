"""Rule-based (causal) energy managers for a series HEV: forward simulations over the cycle.

A controller decides the engine-generator (EGU) power from what it knows at step k only: the
power request of that step and the state of charge at its start. The simulation steps through
time (a loop over steps, inherent to a causal controller); inside a step everything is
vectorised over a batch of runs (several initial SOCs or rule settings at once) and over the
grid of EGU operating points.

Battery model (the same as the DP's ``BatteryTransition``): terminal power P, current
``I = (Voc - sqrt(Voc^2 - 4 R P)) / (2 R)``, ``SOC' = SOC - I dt / Q`` (``eta_chg I`` while
charging); Voc(SOC) and R(SOC) linear in a table, R the discharge or the charge resistance by
the sign of P. :func:`series_battery` takes the DP's own transition.

Controllers
-----------
:class:`Thermostat`: EGU on at a fixed power when SOC falls below ``soc_low``, off above
``soc_high`` (hysteresis in between).

:class:`PowerFollower`: the racing-car paper's rule (Asus et al. 2013, Sec. 3.2, 4, Fig. 9, as
reconstructed in docs/references/series_racing.md section 5): P_EG = 0 for |P_req| <= p_idle,
a ramp from 0 at p_idle to p_high at p_full, p_high above p_full, ``p_regen`` while braking
harder than -p_idle; plus an optional SOC correction ``k_soc (soc_ref - SOC)`` (not in the paper;
0 by default). The result is rounded to the EGU's operating-line grid.

In both, the chosen power is then moved to the nearest grid power that keeps the battery within
its SOC window and current limits (a real controller's protection), if there is one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SeriesBattery:
    """Pack model of the causal simulation (pack-level values): OCV [V] and resistances [Ohm]
    on the SOC table ``soc`` [-] (a number: the same at every SOC), capacity [A s]."""

    soc: np.ndarray  # table breakpoints [-]
    voc_V: np.ndarray
    r_ohm: float | np.ndarray  # discharge
    capacity_As: float
    soc_min: float
    soc_max: float
    i_max_dis_A: float = np.inf
    i_max_chg_A: float = np.inf
    r_chg_ohm: float | np.ndarray | None = None  # None: r_ohm
    eta_chg: float = 1.0  # share of the charging current stored [-]

    def _r(self, soc: np.ndarray, r: float | np.ndarray) -> np.ndarray:
        return np.interp(soc, self.soc, np.broadcast_to(np.asarray(r, float), self.soc.shape))

    def current(self, soc: np.ndarray, p_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(current [A], Voc [V]) at terminal power ``p_w`` (NaN current where undeliverable)."""
        voc = np.interp(soc, self.soc, self.voc_V)
        r = self._r(soc, self.r_ohm)
        if self.r_chg_ohm is not None:
            r = np.where(np.asarray(p_w) >= 0, r, self._r(soc, self.r_chg_ohm))
        disc = voc * voc - 4.0 * r * p_w
        i = (voc - np.sqrt(np.where(disc >= 0, disc, np.nan))) / (2.0 * r)
        return i, voc

    def soc_step(self, i: np.ndarray, dt_s: float | np.ndarray) -> np.ndarray:
        """SOC change of current ``i`` [A] over ``dt_s`` [s] (charging stores ``eta_chg``)."""
        stored = np.where(i < 0, self.eta_chg * i, i) if self.eta_chg != 1.0 else i
        return -stored * dt_s / self.capacity_As


def series_battery(tr, soc_min: float, soc_max: float) -> SeriesBattery:
    """The causal simulation's pack from a DP ``BatteryTransition`` ``tr`` (the same tables)."""
    return SeriesBattery(
        soc=np.asarray(tr.soc, float),
        voc_V=np.asarray(tr.voc_V, float),
        r_ohm=np.asarray(tr.r_dis_ohm, float),
        capacity_As=float(tr.capacity_As),
        soc_min=soc_min,
        soc_max=soc_max,
        i_max_dis_A=float(tr.i_max_dis_A),
        i_max_chg_A=float(tr.i_max_chg_A),
        r_chg_ohm=np.asarray(tr.r_chg_ohm, float),
        eta_chg=float(tr.eta_chg),
    )


@dataclass(frozen=True)
class Thermostat:
    """EGU at ``power_W`` from SOC < soc_low until SOC > soc_high."""

    soc_low: float = 0.3
    soc_high: float = 0.5
    power_W: float = 40e3
    name: str = "thermostat"

    def init(self, n: int) -> np.ndarray:
        return np.zeros(n, dtype=bool)

    def __call__(self, p_req_W: float, soc: np.ndarray, state: np.ndarray):
        on = np.where(soc < self.soc_low, True, np.where(soc > self.soc_high, False, state))
        return np.where(on, self.power_W, 0.0), on


@dataclass(frozen=True)
class PowerFollower:
    """The paper's power follower (see the module docstring); powers in W."""

    p_idle_W: float = 20e3
    p_full_W: float = 60e3
    p_high_W: float = 40e3
    p_regen_W: float = 25e3
    k_soc_W: float = 0.0
    soc_ref: float = 0.5
    name: str = "power_follower"

    def init(self, n: int) -> np.ndarray:
        return np.zeros(n, dtype=bool)

    def __call__(self, p_req_W: float, soc: np.ndarray, state: np.ndarray):
        if p_req_W > self.p_full_W:
            base = self.p_high_W
        elif p_req_W > self.p_idle_W:
            base = self.p_high_W * (p_req_W - self.p_idle_W) / (self.p_full_W - self.p_idle_W)
        elif p_req_W < -self.p_idle_W:
            base = self.p_regen_W
        else:
            base = 0.0
        p = base + self.k_soc_W * (self.soc_ref - soc)
        return np.maximum(p, 0.0), state


@dataclass(frozen=True)
class RuleRun:
    """Trajectories of a batch of causal runs: soc (B, N+1), p_egu_W, current_A, voc_V (B, N)."""

    soc: np.ndarray
    p_egu_W: np.ndarray
    current_A: np.ndarray
    voc_V: np.ndarray
    p_ess_W: np.ndarray
    feasible: np.ndarray  # (B,) every step met the battery limits


def simulate_series(
    p_req_W: np.ndarray,
    dt_s: float | np.ndarray,
    soc0: float | np.ndarray,
    battery: SeriesBattery,
    controller,
    egu_grid_W: np.ndarray,
    *,
    aux_W: float = 0.0,
) -> RuleRun:
    """Forward simulation of ``controller`` on the electrical power request ``p_req_W`` (N,)
    over steps of ``dt_s`` [s] (one number, or one per step).

        ``soc0`` may be an array: a batch of runs simulated together. ``egu_grid_W`` holds the EGU's
        operating points (0 = off first); the controller's wish is rounded to it, then moved to the
        nearest point that keeps SOC and current within the limits (if none does, the wish stays and
        the run is marked infeasible). Step k uses only p_req_W[k] and the SOC at its start.
    """
    p_req = np.asarray(p_req_W, float)
    soc_now = np.atleast_1d(np.asarray(soc0, float)).copy()
    b = soc_now.size
    n = p_req.size
    grid = np.asarray(egu_grid_W, float)
    soc = np.empty((b, n + 1))
    soc[:, 0] = soc_now
    p_egu = np.empty((b, n))
    cur = np.empty((b, n))
    vocs = np.empty((b, n))
    ok_all = np.ones(b, dtype=bool)
    state = controller.init(b)
    dts = np.broadcast_to(np.asarray(dt_s, float), (n,))
    for k in range(n):  # causal: step k sees p_req[k] and soc[:, k] only
        wish, state = controller(float(p_req[k]), soc_now, state)
        wish = np.clip(np.asarray(wish, float) * np.ones(b), grid[0], grid[-1])
        # candidates: every grid point for every run, (B, G)
        p_ess = p_req[k] + aux_W - grid[None, :]
        i, voc = battery.current(soc_now[:, None], p_ess)
        voc = np.broadcast_to(voc, i.shape)
        nxt = soc_now[:, None] + battery.soc_step(i, dts[k])
        good = (
            np.isfinite(i)
            & (i <= battery.i_max_dis_A)
            & (-i <= battery.i_max_chg_A)
            & (nxt >= battery.soc_min - 1e-12)
            & (nxt <= battery.soc_max + 1e-12)
        )
        dist = np.abs(grid[None, :] - wish[:, None])
        dist = np.where(good, dist, np.inf)
        j = np.argmin(dist, axis=1)
        none = ~np.isfinite(dist[np.arange(b), j])
        j_wish = np.argmin(np.abs(grid[None, :] - wish[:, None]), axis=1)
        j = np.where(none, j_wish, j)
        ok_all &= ~none
        rows = np.arange(b)
        p_egu[:, k] = grid[j]
        cur[:, k] = i[rows, j]
        vocs[:, k] = voc[rows, j]
        soc_now = np.clip(nxt[rows, j], 0.0, 1.0)
        soc_now = np.where(np.isfinite(soc_now), soc_now, soc[:, k])
        soc[:, k + 1] = soc_now
    return RuleRun(
        soc=soc,
        p_egu_W=p_egu,
        current_A=cur,
        voc_V=vocs,
        p_ess_W=p_req[None, :] + aux_W - p_egu,
        feasible=ok_all,
    )


def make_controller(kind: str, settings: dict):
    """A controller by name (``power_follower`` or ``thermostat``) with settings in kW / SOC."""
    s = dict(settings)
    if kind == "thermostat":
        return Thermostat(
            soc_low=float(s.get("soc_low", 0.3)),
            soc_high=float(s.get("soc_high", 0.5)),
            power_W=float(s.get("power_kw", 40.0)) * 1e3,
        )
    if kind == "power_follower":
        return PowerFollower(
            p_idle_W=float(s.get("p_idle_kw", 20.0)) * 1e3,
            p_full_W=float(s.get("p_full_kw", 60.0)) * 1e3,
            p_high_W=float(s.get("p_high_kw", 40.0)) * 1e3,
            p_regen_W=float(s.get("p_regen_kw", 25.0)) * 1e3,
            k_soc_W=float(s.get("k_soc_kw", 0.0)) * 1e3,
            soc_ref=float(s.get("soc_ref", 0.5)),
        )
    raise ValueError(
        f"unknown rule-based controller {kind!r}; expected power_follower or thermostat"
    )
