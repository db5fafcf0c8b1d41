"""Compiled kernels of the optimal benchmarks: the DP's backward induction and a closed-loop pass.

Both evaluate candidate actions with `physics.step_one` in ACTION mode (engine power = action x
cycle power, the motor covers the rest): one physics for the agent, the rule and the optimum.

Step cost, in kJ:  (fc_kw_in + ess_weight * ess_kw_out) * dt  +  miss_penalty * speed miss (m/s)
  ess_weight = 1: the energy the reward charges (charge depletion, DP)
  ess_weight = 0: fuel only (charge sustaining, DP; the terminal cost keeps the SOC)
  ess_weight = s: ECMS's equivalent fuel power (no cost-to-go)
The speed-miss term is proportional, with no tolerance: an action that holds the trace always
wins over one that does not, and where none can, the one that falls behind least wins.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hev_rl.sim import physics as P

_jit = njit(cache=True, error_model="numpy")
_inline = njit(cache=True, error_model="numpy", inline="always")


@_inline
def interp_uniform(values, soc_lo, soc_step, soc):
    """Linear interpolation of `values` on the uniform grid soc_lo + k * soc_step.

    Outside the grid the end value holds. The grid spans the SOC band that an all-electric and an
    all-engine run bound (plus a margin, `problem.reachable_band`), so runs do not go there.
    """
    x = (soc - soc_lo) / soc_step
    last = values.size - 1
    if x <= 0.0:
        return values[0]
    if x >= last:
        return values[last]
    k = int(x)
    w = x - k
    return values[k] + w * (values[k + 1] - values[k])


@_inline
def step_cost_kj(row, cyc_mps, dt_s, ess_weight, miss_penalty_kj_per_mps):
    """The cost of the step that produced `row` (see the module docstring)."""
    miss_mps = max(cyc_mps - row[P.MPS_ACH], 0.0)
    return ((row[P.FC_KW_IN] + ess_weight * row[P.ESS_KW_OUT]) * dt_s
            + miss_penalty_kj_per_mps * miss_mps)


@_inline
def _battery_limits_equal(row, ref):
    return (row[P.CUR_ESS_MAX_KW_OUT] == ref[P.CUR_ESS_MAX_KW_OUT]
            and row[P.CUR_MAX_ESS_CHG_KW] == ref[P.CUR_MAX_ESS_CHG_KW])


@_jit
def backward_induction(veh, time_s, cyc_mps, sin_slope, cos_slope, hidden, soc_grid, actions,
                       ess_weight, miss_penalty_kj_per_mps, reuse_interior, cost_to_go):
    """Fill cost_to_go[i, j]: the least cost from SOC soc_grid[j] at the end of step i.

    `cost_to_go[T - 1]` must hold the terminal cost on entry. `hidden[i]` is the row that step
    i + 1 starts from apart from its SOC: the part of the state the SOC grid does not carry
    (previous engine and motor power, which set the ramp limits, and the speed).

    In ACTION mode a step reads its starting SOC only through the battery's discharge and charge
    limits (and to update the SOC). So each step is first simulated for every action from one
    interior SOC (mid-window), and a grid point whose battery limits come out the same (one
    probing step tells) takes those rows, its SOC shifted by the same energy change; only points
    near min_soc or max_soc, where a limit depends on SOC, step every action themselves.
    `reuse_interior=False` steps every point and action (tests check the two agree).

    One thread: a step is now so little work (about one step_one per grid point) that a
    parallel loop over the grid spends more on its per-step barrier than it saves, and on a
    loaded machine a descheduled thread stalls every step (HWFET, 500 points: 0.24 s on one
    thread, 11 s on two, with other jobs running).
    """
    n_steps = time_s.size
    n_soc = soc_grid.size
    n_actions = actions.size
    soc_lo = soc_grid[0]
    soc_step = soc_grid[1] - soc_grid[0]
    kwh_per_soc = veh.ess_max_kwh
    soc_mid = 0.5 * (veh.min_soc + veh.max_soc)
    ref_prev = np.empty(P.N_SIGNALS)
    ref_out = np.empty(P.N_SIGNALS)
    ref_limits = np.empty(P.N_SIGNALS)
    ref_cost_kj = np.empty(n_actions)
    ref_dsoc = np.empty(n_actions)
    prev = np.empty(P.N_SIGNALS)
    out = np.empty(P.N_SIGNALS)
    for i in range(n_steps - 1, 0, -1):
        dt_s = time_s[i] - time_s[i - 1]
        after = cost_to_go[i]
        # The reference: every action from mid-window.
        ref_prev[:] = hidden[i - 1]
        ref_prev[P.SOC] = soc_mid
        ref_prev[P.ESS_KWH] = soc_mid * kwh_per_soc
        n_ref = n_actions
        for k in range(n_actions):
            P.step_one(veh, dt_s, cyc_mps[i], sin_slope[i], cos_slope[i], ref_prev, actions[k],
                       P.ACTION, ref_out)
            if k == 0:
                ref_limits[:] = ref_out
            ref_cost_kj[k] = step_cost_kj(ref_out, cyc_mps[i], dt_s, ess_weight,
                                          miss_penalty_kj_per_mps)
            ref_dsoc[k] = (ref_prev[P.ESS_KWH] - ref_out[P.ESS_KWH]) / kwh_per_soc
            if ref_out[P.TRANS_KW_IN_REQ] <= 0.0:
                n_ref = k + 1  # no traction demand: every action gives the engine nothing
                break
        prev[:] = hidden[i - 1]
        for j in range(n_soc):
            soc = soc_grid[j]
            prev[P.SOC] = soc
            prev[P.ESS_KWH] = soc * kwh_per_soc
            P.step_one(veh, dt_s, cyc_mps[i], sin_slope[i], cos_slope[i], prev, actions[0],
                       P.ACTION, out)
            best = (step_cost_kj(out, cyc_mps[i], dt_s, ess_weight, miss_penalty_kj_per_mps)
                    + interp_uniform(after, soc_lo, soc_step, out[P.SOC]))
            if reuse_interior and _battery_limits_equal(out, ref_limits):
                for k in range(1, n_ref):
                    cost = ref_cost_kj[k] + interp_uniform(after, soc_lo, soc_step,
                                                           soc - ref_dsoc[k])
                    if cost < best:
                        best = cost
            elif out[P.TRANS_KW_IN_REQ] > 0.0:
                for k in range(1, n_actions):
                    P.step_one(veh, dt_s, cyc_mps[i], sin_slope[i], cos_slope[i], prev,
                               actions[k], P.ACTION, out)
                    cost = (step_cost_kj(out, cyc_mps[i], dt_s, ess_weight,
                                         miss_penalty_kj_per_mps)
                            + interp_uniform(after, soc_lo, soc_step, out[P.SOC]))
                    if cost < best:
                        best = cost
            cost_to_go[i - 1, j] = best


@_jit
def closed_loop(veh, time_s, cyc_mps, sin_slope, cos_slope, init_soc, actions, ess_weight,
                ess_weight_per_soc, soc_reference, miss_penalty_kj_per_mps, soc_grid, cost_to_go,
                traces, chosen):
    """Drive the cycle from the actual state, each step taking the action of least
    step cost (+ interpolated cost-to-go, if `cost_to_go` has rows); ties go to the lower action.

    The battery's weight in step i is ess_weight + ess_weight_per_soc * (soc_reference[i - 1]
    - SOC at the step's start): ECMS's SOC feedback (ess_weight_per_soc = 0 for the DP).

    Writes the rows into traces (T, N_SIGNALS), the actions into chosen (T,; chosen[0] unused)
    and returns the summed step cost, kJ.
    """
    use_cost_to_go = cost_to_go.shape[0] > 0
    soc_lo = soc_grid[0]
    soc_step = soc_grid[1] - soc_grid[0] if soc_grid.size > 1 else 1.0
    P.initial_row(veh, init_soc, cyc_mps[0], traces[0])
    chosen[0] = 0.0
    out = np.empty(P.N_SIGNALS)
    total_kj = 0.0
    for i in range(1, time_s.size):
        dt_s = time_s[i] - time_s[i - 1]
        weight = ess_weight + ess_weight_per_soc * (soc_reference[i - 1] - traces[i - 1, P.SOC])
        best = np.inf
        best_step_kj = 0.0
        for k in range(actions.size):
            P.step_one(veh, dt_s, cyc_mps[i], sin_slope[i], cos_slope[i], traces[i - 1],
                       actions[k], P.ACTION, out)
            step_kj = step_cost_kj(out, cyc_mps[i], dt_s, weight, miss_penalty_kj_per_mps)
            cost = step_kj
            if use_cost_to_go:
                cost += interp_uniform(cost_to_go[i], soc_lo, soc_step, out[P.SOC])
            if cost < best:
                best = cost
                best_step_kj = step_kj
                chosen[i] = actions[k]
                traces[i, :] = out
            if out[P.TRANS_KW_IN_REQ] <= 0.0:
                break  # no traction demand: every action gives the engine nothing
        total_kj += best_step_kj
    return total_kj
