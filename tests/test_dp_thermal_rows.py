"""Issue 27, item 2: the rows kernel of the pack-temperature DP
(``kernels_nd.stage_backward_pack_thermal_rows``, a temperature-independent resistance) gives
the per-point kernel's cost-to-go, level and policy to the last bit at every stage
(``kernels_nd.stage_backward_pack_thermal``, itself pinned to the callback path's numpy model
by tests/test_dp_speed_kernels.py), with the temperature points in one segment per row
(1 s stages), in several with the cell picked among three (60 s stages: the next cell's
offset drifts by more than ``SEG_DRIFT`` over the row) and with cells farther than that within
a segment (600 s stages), done one by one after it.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import ROOT

from hevstudy.dp import engine_nd as ND
from hevstudy.dp import kernels_nd as KN

THERMAL = ROOT / "configs" / "series_phev_thermal.yaml"


def _thermal_problem(n_soc: int, n_temp: int, n_u: int, max_stage_s: float):
    from hevstudy.dp.formulations import series
    from hevstudy.dp.formulations import series_thermal as stm
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.schemas.load import build_study, load_study_data

    # configs/series_phev_thermal.yaml on one trip and a 1 h charging park (as
    # tests/test_thermal.py): 1 s stages on the trip, max_stage_s ones in the park
    d = copy.deepcopy(load_study_data(THERMAL))
    d["cycle"]["repeat"] = 1
    d["cycle"]["parking"] = [{"at_s": 1800, "duration_s": 3600, "charging": True, "dt_s": 600}]
    d["method"] = "dp"
    study = build_study(d, file=str(THERMAL), base_dir=ROOT / "configs")
    cycle = mission_cycle(study, ROOT / "configs")
    prob, names, _kw = series.study_arguments(study, cycle, str(THERMAL))
    dp = stm.from_problem(
        prob, names=names, n_soc=n_soc, n_temp=n_temp, n_u=n_u, n_brake=4, max_stage_s=max_stage_s
    )
    return dp.problem


def _backward_arrays(p, rows: bool):
    windows = ND._check_problem(p)
    _, n_m, n_u, n = ND._sizes(p)
    shape = (n_m,) + tuple(g.n for g in p.grids)
    J = np.empty((n + 1,) + shape)
    L = np.empty_like(J)
    P = np.empty((n,) + shape, ND.policy_dtype(n_m * n_u))
    pts = np.meshgrid(*[g.points for g in p.grids], indexing="ij")
    L[n] = ND.level_exact(tuple(pts), p.grids, windows)
    J[n] = np.asarray(p.terminal_cost(tuple(pts), 0), float) if p.terminal_cost else 0.0
    KN.backward_pack_thermal(p, windows, J, L, P, 1e4, 1, rows=rows)
    return J, L, P


@pytest.mark.parametrize("max_stage_s", [60.0, 600.0])
def test_thermal_rows_kernel_equals_point_kernel_bit_for_bit(max_stage_s):
    # 9 SOC x (23 + 2) temperature points x 9 controls: 25 points, 32 in whole vectors
    p = _thermal_problem(9, 23, 9, max_stage_s)
    assert p.alpha_per_k == 0.0  # the rows kernel's case
    n2 = p.grids[1].n
    assert n2 == 25
    drift = np.array([(1.0 - p.decay(k)) * n2 for k in range(p.n_stages)])
    # 1 s stages: the row in one segment; the park's stages: in segments of 8 or 16 points
    assert (drift < KN.SEG_DRIFT).any() and (drift >= KN.SEG_DRIFT).any()
    if max_stage_s == 600.0:
        # 600 s stages (decay 0.59, the thermal time constant about 1130 s): the offset moves
        # by 0.41 cell per point, 3.3 over a segment of 8 (the least), so points of a segment
        # lie three or more cells above its base: the one-by-one path
        assert (drift / n2 * 8 > 3.0).any()
    new = _backward_arrays(p, rows=True)
    old = _backward_arrays(p, rows=False)
    for a, b in zip(new, old):
        assert np.array_equal(a, b)
    # the rows kernel runs stages 0 .. n - 2 (the last: the per-point kernel): some with dead
    # grid points at the next stage (the dead-corner rule; 108 stages, measured) and with
    # points from which no control keeps the windows reachable (the least-level choice
    # recomputed by _least_level_pack; tens of thousands of points, measured)
    n = p.n_stages
    lv = old[1]
    assert (lv[1:n] >= KN.LEVEL_DEAD_AT).any()
    assert ((lv[: n - 1] > KN.LEVEL_TOL) & (lv[: n - 1] < KN.LEVEL_DEAD_AT)).any()
