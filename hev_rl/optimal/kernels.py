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


@_inline
def _battery_limits(veh, soc, dt_s):
    """The battery's discharge and charge limits (kW) of a step from `soc`, computed as
    `physics._component_limits` does (the same expressions, so the same floating-point
    results)."""
    if veh.ess_max_kwh == 0 or soc < veh.min_soc:
        cap_dischg = 0.0
    else:
        cap_dischg = veh.ess_max_kwh * veh.ess_eff_sqrt * 3.6e3 * (soc - veh.min_soc) / dt_s
    if veh.ess_max_kwh == 0 or veh.ess_max_kw == 0:
        cap_chg = 0.0
    else:
        cap_chg = max((veh.max_soc - soc) * veh.ess_max_kwh * 1 / veh.ess_eff_sqrt
                      / (dt_s * 1 / 3.6e3), 0.0)
    return min(veh.ess_max_kw, cap_dischg), min(cap_chg, veh.ess_max_kw)


@_jit
def free_limits_kw(veh):
    """(discharge, charge) battery limits, kW, at or above which no ACTION-mode step depends on
    them: every limit derived from them (the motor's electric input, its drive power through
    `safe_drive_kw`, its regeneration through `safe_regen_kw`, the aux load's share) then takes
    its other term, so a step's outcome is that of a battery of unlimited power. An HEV's
    battery in FASTSim's DB often has ess_max_kw = 1000: its limits are the charge left within
    the step, different at every SOC, yet over most of the window far above the motor's."""
    aux_kw = veh.aux_in_kw
    drive = max(veh.mc_max_elec_in_kw, veh.mc_max_kw / veh.mc_full_eff_array[-1])
    if veh.mc_drive_end_draw_max.size:
        drive = max(drive, veh.mc_drive_end_draw_max.max())
    regen = veh.mc_max_kw
    if veh.mc_regen_end_charge_max.size:
        regen = max(regen, veh.mc_regen_end_charge_max.max())
    # a kW of margin: the thresholds are strict, never at a floating-point boundary
    return aux_kw + drive + 1.0, max(regen, veh.mc_max_kw) + aux_kw + 1.0


@_inline
def _same_outcome(veh, soc, dt_s, ref, free_out_kw, free_chg_kw):
    """A step from `soc` has the outcome of the reference row's step (`ref`, from another SOC)
    but for the charge it starts from: its battery limits are the reference's, or both sets are
    at or above `free_limits_kw`. Known without stepping."""
    out_kw, chg_kw = _battery_limits(veh, soc, dt_s)
    ref_out_kw, ref_chg_kw = ref[P.CUR_ESS_MAX_KW_OUT], ref[P.CUR_MAX_ESS_CHG_KW]
    if out_kw == ref_out_kw and chg_kw == ref_chg_kw:
        return True
    return (out_kw >= free_out_kw and chg_kw >= free_chg_kw and ref_out_kw >= free_out_kw
            and ref_chg_kw >= free_chg_kw)


@_inline
def _met_at_trace(row, cyc_mps):
    """(whether the step that produced `row` met the trace at its first test, at the cycle's own
    speed, and then the transmission output it was asked for). A step that first fell short
    and was re-solved ends below the trace's speed or not met: only a first-test pass ends both
    at the trace and met."""
    # (a re-solved step's output is the limit it fell short of: another point's lower limit
    # re-solves to another speed)
    met = row[P.CYC_MET] > 0.5 and row[P.MPS_ACH] == cyc_mps
    return met, row[P.TRANS_KW_OUT]


@_inline
def _screens_actions(row, ref, veh):
    """A grid point's first action (`row`) and the reference's (`ref`) share what every action
    of a traction step reads from SOC but the motor's limits: the traction demand and the aux
    split (the engine's limit does not read SOC). Then `_action_unlimited` can tell, action by
    action, which outcomes are the reference's. Returns (whether they do, aux from the engine)."""
    cur_max_fc = ref[P.CUR_MAX_FC_KW_OUT]
    aux_ess_ref, aux_fc = P._aux_split(veh, ref[P.CUR_ESS_MAX_KW_OUT], cur_max_fc)
    aux_ess, _ = P._aux_split(veh, row[P.CUR_ESS_MAX_KW_OUT], cur_max_fc)
    same = (aux_ess == aux_ess_ref and row[P.CUR_MAX_FC_KW_OUT] == cur_max_fc
            and row[P.TRANS_KW_IN_REQ] == ref[P.TRANS_KW_IN_REQ])
    return same, aux_fc


@_inline
def _action_unlimited(veh, mode, action, trans_in_req, trans_out_req, hold, cur_max_fc,
                      aux_from_fc, ref_mc_out_kw, ref_regen_kw, mc_out_kw, regen_kw):
    """At a traction step met from the reference SOC, does `action` come out the same from a
    grid point whose motor limits (drive `mc_out_kw`, regen `regen_kw`, from its battery's) are
    not the reference's? It does where neither set binds it: the shield asks the engine for the
    same power under both (`physics._engine_for_traction`), the trace is met under both, and the
    motor's share lies within both. Then every later part of the step (battery output, engine,
    costs) is the same, and only the charge it starts from differs. The same expressions as
    `physics.step_one`, so the same floating-point results; the aux split (`_aux_split`) must
    already be the same at both."""
    fc_ref, raised_ref, _ = P._engine_for_traction(veh, action, mode, trans_in_req,
                                                   ref_mc_out_kw, hold, cur_max_fc,
                                                   aux_from_fc, np.inf)
    fc, raised, trans_max = P._engine_for_traction(veh, action, mode, trans_in_req, mc_out_kw,
                                                   hold, cur_max_fc, aux_from_fc, np.inf)
    # (`raised` sets the shield's flag in the row; it can differ where fc does not, at the
    # engine's limit)
    # (with no traction limit the transmission's bound is the motor's and engine's alone; the
    # reference, met, was within the traction limit, which does not depend on SOC)
    if fc != fc_ref or raised != raised_ref or trans_out_req > trans_max:
        return False
    # (met, the motor's share is within its drive limit up to rounding: checked, so that
    # rounding cannot let one through)
    mc_kw = P._trans_in(veh, trans_out_req) - fc
    return (mc_kw >= -regen_kw and mc_kw >= -ref_regen_kw and mc_kw <= mc_out_kw
            and mc_kw <= ref_mc_out_kw)


@_jit
def backward_induction(veh, time_s, cyc_mps, sin_slope, cos_slope, hidden, soc_grid, actions,
                       ess_weight, miss_penalty_kj_per_mps, reuse_interior, screen_actions,
                       cost_to_go):
    """Fill cost_to_go[i, j]: the least cost from SOC soc_grid[j] at the end of step i.

    `cost_to_go[T - 1]` must hold the terminal cost on entry. `hidden[i]` is the row that step
    i + 1 starts from apart from its SOC: the part of the state the SOC grid does not carry
    (previous engine and motor power, which set the ramp limits, and the speed).

    In ACTION mode a step reads its starting SOC only through the battery's discharge and charge
    limits (and to update the SOC). So each step is first simulated for every action from one
    interior SOC (mid-window), and a grid point whose battery limits come out the same takes
    those rows, its SOC shifted by the same energy change; only points near min_soc or max_soc,
    where a limit depends on SOC, step every action themselves. Where the point's limits are the
    reference's (both at ess_max_kw: most of a long trip's wide band), or both sets are too
    high to bind (`free_limits_kw`: an HEV's 1000 kW battery), that is known without stepping
    (`_same_outcome`); elsewhere one probing step tells. Where it tells that the limits differ
    (a small battery near either end of its window: within a 1 s step it can give or take less
    than the motor moves), the point still takes the reference's row for each action its own
    motor limits do not bind (`_action_unlimited`: at a traction step, most actions of a point
    near min_soc charge or ask little of the motor, near max_soc most discharge), and steps
    only the others (`screen_actions=False` steps them all, as before).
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
    free_out_kw, free_chg_kw = free_limits_kw(veh)
    ref_prev = np.empty(P.N_SIGNALS)
    ref_out = np.empty(P.N_SIGNALS)
    ref_limits = np.empty(P.N_SIGNALS)
    ref_cost_kj = np.empty(n_actions)
    ref_dsoc = np.empty(n_actions)
    ref_met = np.zeros(n_actions, dtype=np.bool_)
    ref_trans_out_kw = np.empty(n_actions)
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
            ref_met[k], ref_trans_out_kw[k] = _met_at_trace(ref_out, cyc_mps[i])
            if ref_out[P.TRANS_KW_IN_REQ] <= 0.0:
                n_ref = k + 1  # no traction demand: every action gives the engine nothing
                break
        prev[:] = hidden[i - 1]
        hold = P._shield_hold(veh, dt_s, prev[P.FC_FORCED_ON], prev[P.FC_TIME_ON_S], P.ACTION)
        for j in range(n_soc):
            soc = soc_grid[j]
            if reuse_interior and _same_outcome(veh, soc, dt_s, ref_limits, free_out_kw,
                                                free_chg_kw):
                best = ref_cost_kj[0] + interp_uniform(after, soc_lo, soc_step, soc - ref_dsoc[0])
                for k in range(1, n_ref):
                    cost = ref_cost_kj[k] + interp_uniform(after, soc_lo, soc_step,
                                                           soc - ref_dsoc[k])
                    if cost < best:
                        best = cost
                cost_to_go[i - 1, j] = best
                continue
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
                # each action as the reference's where the point's motor limits do not bind it
                screen, aux_fc = _screens_actions(out, ref_limits, veh)
                screen = screen and reuse_interior and screen_actions and n_ref == n_actions
                trans_in_req, cur_max_fc = out[P.TRANS_KW_IN_REQ], out[P.CUR_MAX_FC_KW_OUT]
                mc_out_kw, regen_kw = out[P.CUR_MAX_MC_KW_OUT], out[P.CUR_MAX_MECH_MC_KW_IN]
                for k in range(1, n_actions):
                    if screen and ref_met[k] and _action_unlimited(
                            veh, P.ACTION, actions[k], trans_in_req, ref_trans_out_kw[k], hold,
                            cur_max_fc, aux_fc, ref_limits[P.CUR_MAX_MC_KW_OUT],
                            ref_limits[P.CUR_MAX_MECH_MC_KW_IN], mc_out_kw, regen_kw):
                        cost = ref_cost_kj[k] + interp_uniform(after, soc_lo, soc_step,
                                                               soc - ref_dsoc[k])
                    else:
                        P.step_one(veh, dt_s, cyc_mps[i], sin_slope[i], cos_slope[i], prev,
                                   actions[k], P.ACTION, out)
                        cost = (step_cost_kj(out, cyc_mps[i], dt_s, ess_weight,
                                             miss_penalty_kj_per_mps)
                                + interp_uniform(after, soc_lo, soc_step, out[P.SOC]))
                    if cost < best:
                        best = cost
            cost_to_go[i - 1, j] = best


@_inline
def miss_ahead_mps(veh, time_s, cyc_mps, sin_slope, cos_slope, start_row, i, n_ahead, action,
                   probe, probe_next):
    """Speed missed over steps i + 1 .. i + n_ahead from `start_row` (the state after step i)
    with every step taking `action` (the largest: the engine asked for all the cycle power, the
    motor covering what its ramp cannot): whether the trace can still be held from there.
    `probe`, `probe_next` are scratch rows."""
    probe[:] = start_row
    miss_mps = 0.0
    last = min(i + n_ahead, time_s.size - 1)
    for m in range(i + 1, last + 1):
        P.step_one(veh, time_s[m] - time_s[m - 1], cyc_mps[m], sin_slope[m], cos_slope[m], probe,
                   action, P.ACTION, probe_next)
        miss_mps += max(cyc_mps[m] - probe_next[P.MPS_ACH], 0.0)
        probe[:] = probe_next
    return miss_mps


@_jit
def closed_loop(veh, time_s, cyc_mps, sin_slope, cos_slope, init_soc, actions, ess_weight,
                ess_weight_per_soc, soc_reference, miss_penalty_kj_per_mps, soc_grid, cost_to_go,
                traces, chosen, lookahead_steps=0):
    """Drive the cycle from the actual state, each step taking the action of least
    step cost (+ interpolated cost-to-go, if `cost_to_go` has rows); ties go to the lower action.

    The battery's weight in step i is ess_weight + ess_weight_per_soc * (soc_reference[i - 1]
    - SOC at the step's start): ECMS's SOC feedback (ess_weight_per_soc = 0 for the DP).

    `lookahead_steps` > 0: a candidate is also charged the miss penalty for the speed that the
    next `lookahead_steps` steps would miss from its state with the engine asked for everything
    (`miss_ahead_mps`). The cost-to-go comes from a backward pass that relaxes the engine's ramp,
    so it cannot see a state that is only ramp-infeasible: a battery run down to min_soc while
    the engine is off at speed, from which the engine needs several seconds to take the load
    (the DP on 4 x WLTP-C3 fell 0.16 m/s behind there). Where every candidate misses alike
    (a motor at its limit, whatever the engine does) the charge changes no choice.

    Writes the rows into traces (T, N_SIGNALS), the actions into chosen (T,; chosen[0] unused)
    and returns the summed step cost, kJ (without the lookahead charges).
    """
    use_cost_to_go = cost_to_go.shape[0] > 0
    soc_lo = soc_grid[0]
    soc_step = soc_grid[1] - soc_grid[0] if soc_grid.size > 1 else 1.0
    P.initial_row(veh, init_soc, cyc_mps[0], traces[0])
    chosen[0] = 0.0
    out = np.empty(P.N_SIGNALS)
    probe = np.empty(P.N_SIGNALS)
    probe_next = np.empty(P.N_SIGNALS)
    most_engine = actions[actions.size - 1]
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
            if lookahead_steps > 0:
                cost += miss_penalty_kj_per_mps * miss_ahead_mps(
                    veh, time_s, cyc_mps, sin_slope, cos_slope, out, i, lookahead_steps,
                    most_engine, probe, probe_next)
            if cost < best:
                best = cost
                best_step_kj = step_kj
                chosen[i] = actions[k]
                traces[i, :] = out
            if out[P.TRANS_KW_IN_REQ] <= 0.0:
                break  # no traction demand: every action gives the engine nothing
        total_kj += best_step_kj
    return total_kj


@_jit
def greedy_choice(veh, dt_s, cyc_mps, sin_slope, cos_slope, prev, shares, mode, s,
                  miss_price_kj_per_mps, start_kj, stop_kj, on_kj):
    """Per run b, the index of the candidate engine share (shares[b, k]) of least
    (fc_kw_in + s[b] x ess_kw_out) x dt + miss price x speed miss for the step from row prev[b],
    each candidate stepped on the loop in `mode` (the env's shield); ties go to the lower k.
    Adaptive ECMS's step (`ActionMap.greedy_actions`). Its hysteresis on the engine's state: a
    candidate that starts the engine (it gave nothing the step before) also pays start_kj[b],
    one that stops it while the road asks for power pays stop_kj[b] (0, 0: switching free); one
    that runs the engine pays on_kj[b] (a bias for or against the engine, any sign; 0: none).
    Where the road asks no power, the first candidate is taken without stepping the others
    (they give the engine nothing alike): the same traces to the bit, in 0.66 x the CPU of a
    calibration's pass on a real day (no power asked on 44 % of its steps) and 0.74 x on
    WLTP-C3 (41 %; scripts/bench_greedy.py)."""
    n_runs, n_candidates = shares.shape
    out = np.empty(P.N_SIGNALS)
    best = np.zeros(n_runs, dtype=np.int64)
    for b in range(n_runs):
        least = np.inf
        was_on = prev[b, P.FC_KW_OUT] > 0.0
        for k in range(n_candidates):
            P.step_one(veh, dt_s[b], cyc_mps[b], sin_slope[b], cos_slope[b], prev[b],
                       shares[b, k], mode, out)
            cost = step_cost_kj(out, cyc_mps[b], dt_s[b], s[b], miss_price_kj_per_mps)
            on = out[P.FC_KW_OUT] > 0.0
            if on:
                cost += on_kj[b]
            if on and not was_on:
                cost += start_kj[b]
            elif was_on and not on and out[P.TRANS_KW_IN_REQ] > 0.0:
                cost += stop_kj[b]
            if cost < least:
                least = cost
                best[b] = k
            if out[P.TRANS_KW_IN_REQ] <= 0.0:
                # no traction demand: every candidate gives the engine nothing, so every one
                # steps to this row at this cost, and the first is the tie's winner
                break
    return best


# --- the engine's state: a start costs fuel ----------------------------------------------------
# With a start cost (or load-point shifting) the DP's state is (engine on or off, SOC): a step
# from an engine that was off starts it (a cost of its own, `start_cost_kj`) and ramps it from
# nothing, one from an engine that was on does neither. `mode` is the loop's (ACTION, with
# physics.ENGINE_KW when the actions are engine powers in kW).

@_inline
def _is_on(row):
    return row[P.FC_KW_OUT] > 0.0


@_jit
def backward_induction_engine(veh, time_s, cyc_mps, sin_slope, cos_slope, hidden, soc_grid,
                              actions, mode, ess_weight, miss_penalty_kj_per_mps, start_cost_kj,
                              reuse_interior, screen_actions, cost_to_go):
    """Fill cost_to_go[i, e, j]: the least cost from SOC soc_grid[j] with the engine on (e = 1)
    or off (e = 0) at the end of step i; `cost_to_go[T - 1]` holds the terminal cost on entry.
    `hidden[e, i]` is the row step i + 1 starts from apart from its SOC, for an engine off
    (engine power 0, so it starts under its ramp limit) or on (relaxed: at full power, so no
    ramp binds; or a forward run's own). A step whose engine gives power from an engine that
    was off pays `start_cost_kj`. `actions[i, k]`: step i's candidates (T, K; with load
    shifting engine powers that include shares of the step's demand). As `backward_induction`,
    every action is stepped once from a reference SOC and the rows reused where the battery's
    limits come out the same, and action by action where they differ but do not bind it."""
    n_steps = time_s.size
    n_soc = soc_grid.size
    n_actions = actions.shape[1]
    soc_lo = soc_grid[0]
    soc_step = soc_grid[1] - soc_grid[0]
    kwh_per_soc = veh.ess_max_kwh
    soc_mid = 0.5 * (veh.min_soc + veh.max_soc)
    free_out_kw, free_chg_kw = free_limits_kw(veh)
    ref_prev = np.empty(P.N_SIGNALS)
    ref_out = np.empty(P.N_SIGNALS)
    ref_limits = np.empty(P.N_SIGNALS)
    ref_cost_kj = np.empty(n_actions)
    ref_dsoc = np.empty(n_actions)
    ref_on = np.zeros(n_actions, dtype=np.int64)
    ref_met = np.zeros(n_actions, dtype=np.bool_)
    ref_trans_out_kw = np.empty(n_actions)
    prev = np.empty(P.N_SIGNALS)
    out = np.empty(P.N_SIGNALS)
    for i in range(n_steps - 1, 0, -1):
        dt_s = time_s[i] - time_s[i - 1]
        for e in range(2):
            start_kj = start_cost_kj if e == 0 else 0.0
            ref_prev[:] = hidden[e, i - 1]
            ref_prev[P.SOC] = soc_mid
            ref_prev[P.ESS_KWH] = soc_mid * kwh_per_soc
            n_ref = n_actions
            for k in range(n_actions):
                P.step_one(veh, dt_s, cyc_mps[i], sin_slope[i], cos_slope[i], ref_prev,
                           actions[i, k], mode, ref_out)
                if k == 0:
                    ref_limits[:] = ref_out
                ref_on[k] = 1 if _is_on(ref_out) else 0
                ref_cost_kj[k] = (step_cost_kj(ref_out, cyc_mps[i], dt_s, ess_weight,
                                               miss_penalty_kj_per_mps) + start_kj * ref_on[k])
                ref_dsoc[k] = (ref_prev[P.ESS_KWH] - ref_out[P.ESS_KWH]) / kwh_per_soc
                ref_met[k], ref_trans_out_kw[k] = _met_at_trace(ref_out, cyc_mps[i])
                if ref_out[P.TRANS_KW_IN_REQ] <= 0.0:
                    n_ref = k + 1  # no traction demand: every action gives the engine nothing
                    break
            prev[:] = hidden[e, i - 1]
            hold = P._shield_hold(veh, dt_s, prev[P.FC_FORCED_ON], prev[P.FC_TIME_ON_S], mode)
            for j in range(n_soc):
                soc = soc_grid[j]
                if reuse_interior and _same_outcome(veh, soc, dt_s, ref_limits, free_out_kw,
                                                    free_chg_kw):
                    best = np.inf
                    for k in range(n_ref):
                        cost = ref_cost_kj[k] + interp_uniform(cost_to_go[i, ref_on[k]], soc_lo,
                                                               soc_step, soc - ref_dsoc[k])
                        if cost < best:
                            best = cost
                    cost_to_go[i - 1, e, j] = best
                    continue
                prev[P.SOC] = soc
                prev[P.ESS_KWH] = soc * kwh_per_soc
                P.step_one(veh, dt_s, cyc_mps[i], sin_slope[i], cos_slope[i], prev,
                           actions[i, 0], mode, out)
                on = 1 if _is_on(out) else 0
                best = (step_cost_kj(out, cyc_mps[i], dt_s, ess_weight, miss_penalty_kj_per_mps)
                        + start_kj * on
                        + interp_uniform(cost_to_go[i, on], soc_lo, soc_step, out[P.SOC]))
                if reuse_interior and _battery_limits_equal(out, ref_limits):
                    for k in range(1, n_ref):
                        cost = ref_cost_kj[k] + interp_uniform(cost_to_go[i, ref_on[k]], soc_lo,
                                                               soc_step, soc - ref_dsoc[k])
                        if cost < best:
                            best = cost
                elif out[P.TRANS_KW_IN_REQ] > 0.0:
                    # each action as the reference's where the point's motor limits do not
                    # bind it
                    screen, aux_fc = _screens_actions(out, ref_limits, veh)
                    screen = (screen and reuse_interior and screen_actions
                              and n_ref == n_actions)
                    trans_in_req, cur_max_fc = out[P.TRANS_KW_IN_REQ], out[P.CUR_MAX_FC_KW_OUT]
                    mc_out_kw, regen_kw = out[P.CUR_MAX_MC_KW_OUT], out[P.CUR_MAX_MECH_MC_KW_IN]
                    for k in range(1, n_actions):
                        if screen and ref_met[k] and _action_unlimited(
                                veh, mode, actions[i, k], trans_in_req, ref_trans_out_kw[k],
                                hold, cur_max_fc, aux_fc, ref_limits[P.CUR_MAX_MC_KW_OUT],
                                ref_limits[P.CUR_MAX_MECH_MC_KW_IN], mc_out_kw, regen_kw):
                            cost = ref_cost_kj[k] + interp_uniform(
                                cost_to_go[i, ref_on[k]], soc_lo, soc_step, soc - ref_dsoc[k])
                        else:
                            P.step_one(veh, dt_s, cyc_mps[i], sin_slope[i], cos_slope[i], prev,
                                       actions[i, k], mode, out)
                            on = 1 if _is_on(out) else 0
                            cost = (step_cost_kj(out, cyc_mps[i], dt_s, ess_weight,
                                                 miss_penalty_kj_per_mps) + start_kj * on
                                    + interp_uniform(cost_to_go[i, on], soc_lo, soc_step,
                                                     out[P.SOC]))
                        if cost < best:
                            best = cost
                cost_to_go[i - 1, e, j] = best


@_jit
def closed_loop_engine(veh, time_s, cyc_mps, sin_slope, cos_slope, init_soc, actions, mode,
                       ess_weight, ess_weight_per_soc, soc_reference, miss_penalty_kj_per_mps,
                       start_cost_kj, soc_grid, cost_to_go, traces, chosen, lookahead_steps=0):
    """`closed_loop` with the engine's state: a candidate that starts the engine (from a step
    that gave it nothing) also pays `start_cost_kj`, and (with a cost-to-go, (T, 2, n_soc)) is
    valued at the cost-to-go of its engine state after the step. Returns the summed step costs
    and start costs, kJ (without the lookahead charges)."""
    use_cost_to_go = cost_to_go.shape[0] > 0
    soc_lo = soc_grid[0]
    soc_step = soc_grid[1] - soc_grid[0] if soc_grid.size > 1 else 1.0
    P.initial_row(veh, init_soc, cyc_mps[0], traces[0])
    chosen[0] = 0.0
    out = np.empty(P.N_SIGNALS)
    probe = np.empty(P.N_SIGNALS)
    probe_next = np.empty(P.N_SIGNALS)
    total_kj = 0.0
    for i in range(1, time_s.size):
        dt_s = time_s[i] - time_s[i - 1]
        weight = ess_weight + ess_weight_per_soc * (soc_reference[i - 1] - traces[i - 1, P.SOC])
        was_on = _is_on(traces[i - 1])
        most_engine = actions[i].max()
        best = np.inf
        best_step_kj = 0.0
        for k in range(actions.shape[1]):
            P.step_one(veh, dt_s, cyc_mps[i], sin_slope[i], cos_slope[i], traces[i - 1],
                       actions[i, k], mode, out)
            on = 1 if _is_on(out) else 0
            step_kj = step_cost_kj(out, cyc_mps[i], dt_s, weight, miss_penalty_kj_per_mps)
            if on == 1 and not was_on:
                step_kj += start_cost_kj
            cost = step_kj
            if use_cost_to_go:
                cost += interp_uniform(cost_to_go[i, on], soc_lo, soc_step, out[P.SOC])
            if lookahead_steps > 0:
                cost += miss_penalty_kj_per_mps * miss_ahead_mps_mode(
                    veh, time_s, cyc_mps, sin_slope, cos_slope, out, i, lookahead_steps,
                    most_engine, mode, probe, probe_next)
            if cost < best:
                best = cost
                best_step_kj = step_kj
                chosen[i] = actions[i, k]
                traces[i, :] = out
            if out[P.TRANS_KW_IN_REQ] <= 0.0:
                break  # no traction demand: every action gives the engine nothing
        total_kj += best_step_kj
    return total_kj


@_inline
def miss_ahead_mps_mode(veh, time_s, cyc_mps, sin_slope, cos_slope, start_row, i, n_ahead,
                        action, mode, probe, probe_next):
    """`miss_ahead_mps` in `mode` (the engine asked for `action` in that mode's unit)."""
    probe[:] = start_row
    miss_mps = 0.0
    last = min(i + n_ahead, time_s.size - 1)
    for m in range(i + 1, last + 1):
        P.step_one(veh, time_s[m] - time_s[m - 1], cyc_mps[m], sin_slope[m], cos_slope[m], probe,
                   action, mode, probe_next)
        miss_mps += max(cyc_mps[m] - probe_next[P.MPS_ACH], 0.0)
        probe[:] = probe_next
    return miss_mps
