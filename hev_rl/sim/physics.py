"""The step physics: FASTSim 2.1.5's per-step vehicle model, re-coded, with the power split as input.

One step advances one run from the end of step i-1 to the end of step i. Its order follows
FASTSim's `SimDrive.solve_step` and is written out once, in `step_one`, as a sequence of named
parts (numba inlines each into the step):

  1. misc            engine-on tag for low SOC (`_misc`; FASTSim's `set_misc_calcs`)
  2. limits          component power limits and ramp limits (`_component_limits`, `set_comp_lims`;
                     ACTION modes: `_action_limits`; RULE: `_rule_trans_limit`)
  3. power demand    road load, regen/friction braking split at the cycle speed (`_road_load`,
                     `_trans_out_required`; `set_power_calcs`); ACTION modes: the engine's share
                     through the shield (`_engine_for_traction`)
  4. achieved speed  if the powertrain cannot deliver, solve the cubic for the reachable speed and
                     recompute the demand there (`_achieved_speed`, `set_ach_speed`)
  5. power split     RULE: FASTSim's hybrid control (`_rule_split`: `set_hybrid_cont_calcs`,
                     `set_fc_forced_state`, `set_hybrid_cont_decisions`);
                     ACTION: engine power = action * cycle power, the motor covers the rest
                     (`_action_split`)
  6. battery         motor electric power, battery output, SOC (`_battery`)
  7. engine          engine output and fuel power (`_engine`, `set_fc_power`)

In ACTION mode the engine's share is known before step 4, so the transmission limit used to decide
whether the trace is met is (motor limit + engine power) rather than (motor + engine limits):
a split that gives the engine too little makes the vehicle fall behind, as the paper intends.
ACTION mode also caps the motor so that its electric draw (or, braking, its charge) never exceeds
what the battery can give (take) in that step; FASTSim's efficiency lookups are step functions,
so without the cap a draw just under a limit could land just over it. RULE mode is FASTSim's
behaviour exactly, quirks included (noted where they matter).

The SHIELD modes are ACTION with a drivability shield (`env.shield`): the engine gives at least
what the motor cannot, and (SHIELD_HOLD) an engine the shield had to raise (start, or top up)
stays on for the vehicle's min_fc_time_on at no less than min(cycle power, max_fc_eff_kw). Both
rules follow FASTSim's own control (its forced-on engine also gives idle_fc_kw at low demand,
which the hold leaves out), so the shield changes the action only where the split asked for
would miss the trace, and for the min on-time after that.

Every quantity of a step is written into a row `out[SIGNAL]` (see `SIGNALS`); the row of step
i-1 is the state that step i starts from. `step_batch` advances a batch of independent runs one
step (vector RL environments, the dynamic-programming grid); `run_batch` drives whole cycles.
Both call `step_one`, so every user of the loop shares one physics.

Units are in the names: kW, kWh, m/s, s. Powers are positive out of a component (battery
discharging, motor driving, engine delivering) and negative into it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math

import llvmlite.binding as llvm
import numpy as np
from numba import njit, prange, types

from hev_rl.sim import constants as C

RULE = 0
ACTION = 1        # the engine gives action x cycle power; what the motor cannot add is missed
SHIELD_FILL = 2   # ACTION, and the engine also covers what the motor cannot give
SHIELD_HOLD = 3   # SHIELD_FILL, and an engine the shield raised keeps running (see step_one)
# A flag on the ACTION modes (mode | ENGINE_KW): the action is the engine's power in kW, not a
# share of the cycle power, so that it may give more than the road asks whatever the demand
# (load-point shifting, up to its limit: the surplus charges the battery within the motor's and
# the battery's limits, `_action_split`). Where the step asks for no traction power (braking,
# standing) the engine gives nothing, as with a share.
ENGINE_KW = 4
SHIELD_MASK = 3   # mode & SHIELD_MASK: the shield part of an ACTION mode

SIGNALS = (
    "mps_ach",                # achieved speed at the end of the step, m/s
    "soc",                    # battery state of charge, fraction
    "ess_kwh",                # battery energy content, kWh
    "ess_kw_out",             # battery terminal output power, kW (negative: charging)
    "fc_kw_out",              # engine shaft output power, kW
    "fc_kw_in",               # fuel power into the engine, kW
    "mc_mech_kw_out",         # motor shaft output power, kW (negative: generating)
    "mc_elec_kw_in",          # motor electric input power, kW
    "trans_kw_out",           # transmission output power achieved, kW
    "trans_kw_in",            # transmission input power achieved, kW
    "trans_kw_in_req",        # transmission input power the cycle asks for ('cycle power'), kW
    "drag_kw",
    "accel_kw",
    "ascent_kw",
    "rr_kw",                  # rolling resistance
    "tire_inertia_kw",        # power into wheel rotational inertia
    "fric_brake_kw",          # friction braking power (>= 0)
    "aux_kw",                 # auxiliary load
    "cyc_met",                # 1 if the powertrain could deliver the cycle's demand
    "high_acc_fc_on",         # 1 if FASTSim's low-SOC engine-on tag is set
    "fc_time_on_s",           # time the engine has been on, s
    "can_pwr_all_elec",       # 1 if the rule-based control could drive electrically
    "fc_forced_on",           # 1 if the minimum engine on-time forces the engine on
    "cur_max_fc_kw_out",      # engine output limit (rating and ramp), kW
    "cur_max_mc_kw_out",      # motor drive limit, kW
    "cur_max_mech_mc_kw_in",  # motor regeneration limit (shaft power in), kW
    "cur_ess_max_kw_out",     # battery discharge limit, kW
    "cur_max_ess_chg_kw",     # battery charge limit, kW
    "cur_max_trans_kw_out",   # transmission output limit used for the trace decision, kW
)
N_SIGNALS = len(SIGNALS)
SIG = {name: k for k, name in enumerate(SIGNALS)}

# Indices as module constants: numba freezes them into the compiled code.
MPS_ACH, SOC, ESS_KWH, ESS_KW_OUT, FC_KW_OUT, FC_KW_IN, MC_MECH_KW_OUT, MC_ELEC_KW_IN = range(8)
(TRANS_KW_OUT, TRANS_KW_IN, TRANS_KW_IN_REQ, DRAG_KW, ACCEL_KW, ASCENT_KW, RR_KW,
 TIRE_INERTIA_KW, FRIC_BRAKE_KW, AUX_KW, CYC_MET, HIGH_ACC_FC_ON, FC_TIME_ON_S,
 CAN_PWR_ALL_ELEC, FC_FORCED_ON, CUR_MAX_FC_KW_OUT, CUR_MAX_MC_KW_OUT, CUR_MAX_MECH_MC_KW_IN,
 CUR_ESS_MAX_KW_OUT, CUR_MAX_ESS_CHG_KW, CUR_MAX_TRANS_KW_OUT) = range(8, N_SIGNALS)

_RHO = C.AIR_DENSITY_KG_PER_M3
_G = C.GRAVITY_MPS2
_MPH_PER_MPS = C.MPH_PER_MPS
_REGEN_A = C.REGEN_A
_REGEN_B = C.REGEN_B
_NEWTON_GAIN = 0.9       # FASTSim's SimDriveParams.newton_gain
_NEWTON_MAX_ITER = 100   # newton_max_iter
_NEWTON_XTOL = 1e-9      # newton_xtol

# Powers are taken with the C library's pow(), as FASTSim's Python does (`x ** 2` on floats):
# LLVM would turn pow(x, 2) into x * x, which rounds differently in the last bit, and where
# FASTSim's control compares SOC with min_soc exactly, a last-bit difference can flip a decision.
# The symbol gets its own name so that LLVM does not recognise (and rewrite) it as pow.
_libm = ctypes.CDLL(ctypes.util.find_library("m") or None)
llvm.add_symbol("hev_rl_libm_pow", ctypes.cast(_libm.pow, ctypes.c_void_p).value)
_pow = types.ExternalFunction("hev_rl_libm_pow", types.float64(types.float64, types.float64))

_jit = njit(cache=True, error_model="numpy")
_inline = njit(cache=True, error_model="numpy", inline="always")
# The step itself runs without numba's reference counting (`_nrt=False`): it allocates nothing,
# and every array it reads (the vehicle's tables, the rows) outlives the call. With counting,
# each named part inlined into it that reads the vehicle's tables adds atomic increments and
# decrements of their counts: 40 % slower, where without them the step is 13 % faster than it
# was as one 228-line function (measured side by side, one thread, WLTP-C3, Prius).
_step_jit = njit(cache=True, error_model="numpy", _nrt=False)


# --- table lookups -----------------------------------------------------------------------------
# FASTSim looks efficiencies up as `table[np.argmax(grid > x) - 1]`: the grid point at or below
# x, with numpy's argmax returning 0 when nothing is greater (so the index wraps to -1, the last).

@_inline
def _argmax_gt(grid, x):
    """np.argmax(grid > x) for an increasing grid: the first index above x, or 0 if none."""
    k = np.searchsorted(grid, x, side="right")
    return k if k < grid.size else 0


@_inline
def _at_or_below(grid, x):
    """np.argmax(grid > x) - 1 with Python's wrap of -1 to the last index."""
    k = _argmax_gt(grid, x) - 1
    return k if k >= 0 else grid.size - 1


@_inline
def _mc_eff_by_out(veh, x_kw):
    """Motor efficiency looked up by shaft power on the output grid (FASTSim's usual form)."""
    j = _argmax_gt(veh.mc_kw_out_array, min(veh.mc_max_kw - 0.01, x_kw)) - 1
    return veh.mc_full_eff_array[max(1, j)]


@_inline
def _mc_eff_by_in(veh, x_kw):
    """Motor efficiency looked up on the electric input grid (FASTSim's form when generating)."""
    j = _argmax_gt(veh.mc_kw_in_array, min(veh.mc_max_elec_in_kw - 0.01, x_kw)) - 1
    return veh.mc_full_eff_array[max(1, j)]


@_inline
def _mc_elec_kw_in(veh, mc_mech_kw_out):
    """Motor electric input for a shaft output (both signed), as `set_hybrid_cont_decisions`."""
    if mc_mech_kw_out == 0:
        return 0.0
    if mc_mech_kw_out < 0:
        if -mc_mech_kw_out == veh.mc_max_elec_in_kw:
            return mc_mech_kw_out * veh.mc_full_eff_array[-1]
        return mc_mech_kw_out * _mc_eff_by_in(veh, -mc_mech_kw_out)
    if mc_mech_kw_out == veh.mc_max_kw:
        return mc_mech_kw_out / veh.mc_full_eff_array[-1]
    return mc_mech_kw_out / _mc_eff_by_out(veh, mc_mech_kw_out)


@_inline
def _fc_kw_in(veh, fc_kw_out):
    """Fuel power for an engine output (`set_fc_power`)."""
    if fc_kw_out == 0:
        return 0.0
    eff = veh.fc_eff_array[_at_or_below(veh.fc_kw_out_array, min(fc_kw_out, veh.fc_max_kw))]
    return fc_kw_out / eff if eff != 0 else 0.0


@_jit
def safe_drive_kw(veh, elec_budget_kw):
    """Largest motor drive power m such that every drive power in [0, m] draws <= the budget.

    With FASTSim's step-wise efficiency the draw is not monotone in the shaft power (it jumps
    where the efficiency grid steps), so a cap on the maximum alone would not bound the draw.
    On segment j = [out[j], out[j+1]) the draw is m / eff[max(1, j)]; the answer lies in the first
    segment whose end draw exceeds the budget, found by bisection on the running maximum of the
    segment-end draws (`VehicleKernel.mc_drive_end_draw_max`).
    """
    if elec_budget_kw <= 0:
        return 0.0
    out = veh.mc_kw_out_array
    j = np.searchsorted(veh.mc_drive_end_draw_max, elec_budget_kw, side="right")
    if j >= out.size - 1:  # every segment fits; only the exact rating has its own efficiency
        if veh.mc_max_kw / veh.mc_full_eff_array[-1] <= elec_budget_kw:
            return veh.mc_max_kw
        return veh.mc_max_kw * (1.0 - 1e-12)
    e = veh.mc_full_eff_array[max(1, j)]
    if out[j] / e > elec_budget_kw:
        return out[j] * (1.0 - 1e-12)  # the draw jumps over the budget at this segment's start
    return elec_budget_kw * e  # the budget is reached inside this segment


@_jit
def safe_regen_kw(veh, charge_budget_kw):
    """Largest motor regeneration (shaft power in) whose charge never exceeds the budget.

    FASTSim looks regeneration efficiency up on the electric-input grid: on segment
    [in[j], in[j+1]) the charge is m * eff[max(1, j)].
    """
    if charge_budget_kw <= 0:
        return 0.0
    grid = veh.mc_kw_in_array
    j = np.searchsorted(veh.mc_regen_end_charge_max, charge_budget_kw, side="right")
    if j >= grid.size - 1:
        return grid[-1] * (1.0 - 1e-12)
    e = veh.mc_full_eff_array[max(1, j)]
    if grid[j] * e > charge_budget_kw:
        return grid[j] * (1.0 - 1e-12)
    return charge_budget_kw / e


# --- the step ----------------------------------------------------------------------------------

@_inline
def _road_load(veh, dt_s, mps_prev, mps, sin_slope, cos_slope, out):
    """Power demand to go from mps_prev to mps in dt_s; writes the load terms, returns wheel kW."""
    v_avg = (mps_prev + mps) / 2.0
    drag_kw = 0.5 * _RHO * veh.drag_coef * veh.frontal_area_m2 * _pow(v_avg, 3.0) / 1000.0
    accel_kw = veh.veh_kg / (2.0 * dt_s) * (_pow(mps, 2.0) - _pow(mps_prev, 2.0)) / 1000.0
    ascent_kw = _G * sin_slope * veh.veh_kg * v_avg / 1000.0
    rr_kw = veh.veh_kg * _G * veh.wheel_rr_coef * cos_slope * (mps_prev + mps) / 2.0 / 1000.0
    inertia = 0.5 * veh.wheel_inertia_kg_m2 * veh.num_wheels
    tire_kw = (inertia * _pow(mps / veh.wheel_radius_m, 2.0) / dt_s
               - inertia * _pow(mps_prev / veh.wheel_radius_m, 2.0) / dt_s) / 1000.0
    out[DRAG_KW] = drag_kw
    out[ACCEL_KW] = accel_kw
    out[ASCENT_KW] = ascent_kw
    out[RR_KW] = rr_kw
    out[TIRE_INERTIA_KW] = tire_kw
    return drag_kw + accel_kw + ascent_kw + rr_kw + tire_kw


@_inline
def _trans_out_required(veh, whl_kw_req, regen_limit_kw, mps_prev, cyc_mps, out):
    """Transmission output the wheels ask for, after regen and friction brakes split braking."""
    # FASTSim evaluates the regen fraction at the mean of the *cycle* speed and the previous
    # achieved speed, in mph.
    mph_mean = (cyc_mps * _MPH_PER_MPS + mps_prev * _MPH_PER_MPS) / 2.0
    regen_frac = veh.max_regen / (1 + _REGEN_A * math.exp(-_REGEN_B * (mph_mean + 1.0)))
    regen_kw = max(min(regen_limit_kw * veh.trans_eff, regen_frac * -whl_kw_req), 0.0)
    fric_kw = -min(regen_kw + whl_kw_req, 0.0)
    out[FRIC_BRAKE_KW] = fric_kw
    return whl_kw_req + fric_kw


@_inline
def _trans_in(veh, trans_kw_out):
    return trans_kw_out / veh.trans_eff if trans_kw_out > 0 else trans_kw_out * veh.trans_eff


@_inline
def _newton_speed(veh, dt_s, mps_prev, sin_slope, cos_slope, trans_kw_limit):
    """Speed at which the wheel power demand equals the limit: FASTSim's damped Newton solve."""
    # Term by term as FASTSim writes them, so that the solve rounds as FASTSim's does.
    mass = veh.veh_kg
    r2 = _pow(veh.wheel_radius_m, 2.0)
    v0 = mps_prev
    drag3 = 1.0 / 16.0 * _RHO * veh.drag_coef * veh.frontal_area_m2
    accel2 = 0.5 * mass / dt_s
    drag2 = 3.0 / 16.0 * _RHO * veh.drag_coef * veh.frontal_area_m2 * v0
    wheel2 = 0.5 * veh.wheel_inertia_kg_m2 * veh.num_wheels / (dt_s * r2)
    drag1 = 3.0 / 16.0 * _RHO * veh.drag_coef * veh.frontal_area_m2 * _pow(v0, 2.0)
    roll1 = 0.5 * mass * _G * veh.wheel_rr_coef * cos_slope
    ascent1 = 0.5 * _G * sin_slope * mass
    accel0 = -0.5 * mass * _pow(v0, 2.0) / dt_s
    drag0 = 1.0 / 16.0 * _RHO * veh.drag_coef * veh.frontal_area_m2 * _pow(v0, 3.0)
    roll0 = 0.5 * mass * _G * veh.wheel_rr_coef * cos_slope * v0
    ascent0 = 0.5 * _G * sin_slope * mass * v0
    wheel0 = -0.5 * veh.wheel_inertia_kg_m2 * veh.num_wheels * _pow(v0, 2.0) / (dt_s * r2)
    t3 = drag3 / 1000.0
    t2 = (accel2 + drag2 + wheel2) / 1000.0
    t1 = (drag1 + roll1 + ascent1) / 1000.0
    t0 = (accel0 + drag0 + roll0 + ascent0 + wheel0) / 1000.0 - trans_kw_limit
    x = max(1.0, v0)
    y = t3 * _pow(x, 3.0) + t2 * _pow(x, 2.0) + t1 * x + t0
    slope_y = 3 * t3 * _pow(x, 2.0) + 2 * t2 * x + t1
    best_x, best_abs_y = x, abs(y)
    iterations = 1
    converged = False
    while iterations < _NEWTON_MAX_ITER and not converged:
        x_prev = x
        x = x_prev * (1 - _NEWTON_GAIN) - _NEWTON_GAIN * (y - x_prev * slope_y) / slope_y
        y = t3 * _pow(x, 3.0) + t2 * _pow(x, 2.0) + t1 * x + t0
        slope_y = 3 * t3 * _pow(x, 2.0) + 2 * t2 * x + t1
        if abs(y) < best_abs_y:
            best_x, best_abs_y = x, abs(y)
        converged = abs((x - x_prev) / x_prev) < _NEWTON_XTOL
        iterations += 1
    return max(best_x, 0.0)


@_inline
def _misc(veh, dt_s, soc_prev, mps_prev, prev_high_acc):
    """1. misc (`set_misc_calcs`): FASTSim keeps the engine on while SOC is below min_soc (and,
    once tagged, until it is back above min_soc + perc_high_acc_buf). Returns (the tag, the
    speed the wheels' traction allows)."""
    reached_buff = soc_prev >= veh.min_soc + veh.perc_high_acc_buf
    high_acc = soc_prev < veh.min_soc or (prev_high_acc > 0.5 and not reached_buff)
    return high_acc, mps_prev + veh.max_trac_mps2 * dt_s


@_inline
def _component_limits(veh, dt_s, soc_prev, prev_fc_kw_out, prev_mc_mech_kw_out, max_trac_mps):
    """2. component limits (`set_comp_lims`): what the engine, battery and motor can give or
    take this step, under their ratings, the charge left and their ramp limits."""
    aux_kw = veh.aux_in_kw
    cur_max_fc = min(veh.fc_max_kw,
                     prev_fc_kw_out + veh.fc_max_kw / veh.fc_sec_to_peak_pwr * dt_s)
    if veh.ess_max_kwh == 0 or soc_prev < veh.min_soc:
        ess_cap_dischg = 0.0
    else:
        ess_cap_dischg = (veh.ess_max_kwh * veh.ess_eff_sqrt * 3.6e3
                          * (soc_prev - veh.min_soc) / dt_s)
    cur_ess_max_out = min(veh.ess_max_kw, ess_cap_dischg)
    if veh.ess_max_kwh == 0 or veh.ess_max_kw == 0:
        ess_cap_chg = 0.0
    else:
        ess_cap_chg = max((veh.max_soc - soc_prev) * veh.ess_max_kwh * 1 / veh.ess_eff_sqrt
                          / (dt_s * 1 / 3.6e3), 0.0)
    cur_max_ess_chg = min(ess_cap_chg, veh.ess_max_kw)
    if veh.is_h2fc:
        cur_max_elec = cur_max_fc + cur_ess_max_out - aux_kw
    else:
        cur_max_elec = cur_ess_max_out - aux_kw
    cur_max_avail_elec = min(cur_max_elec, veh.mc_max_elec_in_kw)
    if cur_max_elec > 0:
        if cur_max_avail_elec == veh.mc_max_elec_in_kw:
            mc_elec_in_lim = min(veh.mc_kw_out_array[-1], veh.mc_max_kw)
        else:
            j = _at_or_below(veh.mc_kw_in_array,
                             min(veh.mc_max_elec_in_kw - 0.01, cur_max_avail_elec))
            mc_elec_in_lim = min(veh.mc_kw_out_array[j], veh.mc_max_kw)
    else:
        mc_elec_in_lim = 0.0
    mc_transi_lim = abs(prev_mc_mech_kw_out) + veh.mc_max_kw / veh.mc_sec_to_peak_pwr * dt_s
    stop_start_gate = 0.0 if veh.stop_start else 1.0
    cur_max_mc_out = max(min(mc_elec_in_lim, mc_transi_lim, stop_start_gate * veh.mc_max_kw),
                         -veh.mc_max_kw)
    if cur_max_mc_out == 0:
        cur_max_mc_elec_in = 0.0
    elif cur_max_mc_out == veh.mc_max_kw:
        cur_max_mc_elec_in = cur_max_mc_out / veh.mc_full_eff_array[-1]
    else:
        cur_max_mc_elec_in = cur_max_mc_out / _mc_eff_by_out(veh, cur_max_mc_out)
    if cur_max_ess_chg == 0:
        cur_max_mech_mc_in = 0.0
    elif veh.mc_max_kw == cur_max_ess_chg:
        cur_max_mech_mc_in = min(veh.mc_max_kw, cur_max_ess_chg / veh.mc_full_eff_array[-1])
    else:
        cur_max_mech_mc_in = min(veh.mc_max_kw, cur_max_ess_chg / _mc_eff_by_out(veh, cur_max_ess_chg))
    cur_max_trac = (veh.wheel_coef_of_fric * veh.drive_axle_weight_frac * veh.veh_kg * _G
                    / (1 + veh.veh_cg_m * veh.wheel_coef_of_fric / veh.wheel_base_m)
                    / 1000.0 * max_trac_mps)
    return (cur_max_fc, cur_ess_max_out, cur_max_ess_chg, cur_max_elec, mc_elec_in_lim,
            cur_max_mc_out, cur_max_mc_elec_in, cur_max_mech_mc_in, cur_max_trac)


@_inline
def _shield_hold(veh, dt_s, prev_forced_on, prev_fc_time_on, mode):
    """Is an engine that the shield raised still in its minimum on-time? FC_FORCED_ON carries
    the shield's flag from step to step in the ACTION modes."""
    return ((mode & SHIELD_MASK) == SHIELD_HOLD and prev_forced_on > 0.5
            and prev_fc_time_on < veh.min_fc_time_on - dt_s)


@_inline
def _aux_split(veh, cur_ess_max_out, cur_max_fc):
    """The ACTION modes' aux load: (from the battery, from the engine). The battery carries it
    while it can; the engine takes what it cannot."""
    aux_kw = veh.aux_in_kw
    aux_from_ess = 0.0 if veh.no_elec_aux else min(aux_kw, cur_ess_max_out)
    aux_from_fc = min(aux_kw - aux_from_ess, max(cur_max_fc, 0.0))
    return aux_kw - aux_from_fc, aux_from_fc


@_inline
def _action_limits(veh, dt_s, prev_forced_on, prev_fc_time_on, mode, cur_max_fc, cur_ess_max_out, cur_max_ess_chg,
                   cur_max_mc_out, cur_max_mech_mc_in):
    """2b. the ACTION modes' limits: who carries the aux load, the motor capped to what the
    battery can give (take) this step, and whether the shield still holds an engine it raised.
    Returns (aux from the battery, aux from the engine, the hold, motor drive and regen
    limits)."""
    shield_hold = _shield_hold(veh, dt_s, prev_forced_on, prev_fc_time_on, mode)
    aux_from_ess, aux_from_fc = _aux_split(veh, cur_ess_max_out, cur_max_fc)
    cur_max_mc_out = min(cur_max_mc_out, safe_drive_kw(veh, cur_ess_max_out - aux_from_ess))
    cur_max_mech_mc_in = min(cur_max_mech_mc_in,
                             safe_regen_kw(veh, cur_max_ess_chg + aux_from_ess))
    return aux_from_ess, aux_from_fc, shield_hold, cur_max_mc_out, cur_max_mech_mc_in


@_inline
def _rule_trans_limit(veh, high_acc, cur_max_fc, cur_max_mc_out, cur_max_elec, cur_max_trac):
    """2c. RULE mode: the transmission output limit the trace is judged against."""
    aux_kw = veh.aux_in_kw
    if veh.no_elec_sys or veh.no_elec_aux or high_acc:
        # (H2FC: the fuel cell is already inside cur_max_elec.)
        fc_term = 0.0 if veh.is_h2fc else cur_max_fc
        return min((cur_max_mc_out + fc_term - aux_kw) * veh.trans_eff,
                   cur_max_trac / veh.trans_eff)
    # FASTSim subtracts min(cur_max_elec, 0): when the battery cannot even carry the aux load
    # this *adds* that shortfall to the limit. Kept as is, since RULE mode is FASTSim's.
    fc_term = 0.0 if veh.is_h2fc else cur_max_fc
    return min((cur_max_mc_out + fc_term - min(cur_max_elec, 0.0)) * veh.trans_eff,
               cur_max_trac / veh.trans_eff)


@_inline
def _engine_for_traction(veh, action, mode, trans_in_req, cur_max_mc_out, shield_hold,
                         cur_max_fc, aux_from_fc, cur_max_trac):
    """3b. the ACTION modes: the engine's share of the cycle power, through the shield, within
    its limit. Returns (engine power for traction, whether the shield raised it, the
    transmission output limit the trace is judged against)."""
    if mode & ENGINE_KW:
        fc_for_traction = action if trans_in_req > 0.0 else 0.0
    else:
        fc_for_traction = action * max(trans_in_req, 0.0)
    shield_raised = False
    if (mode & SHIELD_MASK) >= SHIELD_FILL:
        # The shield: the engine gives at least what the motor cannot (FASTSim's control
        # starts the engine exactly then), and, while an engine it raised is in the
        # vehicle's min_fc_time_on, at least min(cycle power, max_fc_eff_kw), about what
        # FASTSim's control asks of a forced-on engine. Without the hold the engine would
        # drop to 0 between two steps of a launch and restart from 0 under its ramp limit.
        motor_short_kw = trans_in_req - cur_max_mc_out
        shield_raised = motor_short_kw > fc_for_traction
        fc_floor = motor_short_kw
        if shield_hold:
            fc_floor = max(fc_floor, min(trans_in_req, veh.max_fc_eff_kw))
        fc_for_traction = max(fc_for_traction, fc_floor)
    fc_for_traction = min(fc_for_traction, max(cur_max_fc - aux_from_fc, 0.0))
    cur_max_trans_out = min((cur_max_mc_out + fc_for_traction) * veh.trans_eff,
                            cur_max_trac / veh.trans_eff)
    return fc_for_traction, shield_raised, cur_max_trans_out


@_inline
def _achieved_speed(veh, dt_s, mps_prev, cyc_mps, sin_slope, cos_slope, trans_out_req,
                    cur_max_trans_out, cur_max_mech_mc_in, out):
    """4. achieved speed (`set_ach_speed`): if the powertrain cannot deliver, the speed it can
    reach (the cubic, by FASTSim's Newton solve) and the demand there. Returns (speed, trace
    met, transmission output and input)."""
    cyc_met = trans_out_req <= cur_max_trans_out
    mps_ach = cyc_mps
    if not cyc_met:
        mps_ach = min(_newton_speed(veh, dt_s, mps_prev, sin_slope, cos_slope,
                                    cur_max_trans_out), cyc_mps)
        whl_kw_req = _road_load(veh, dt_s, mps_prev, mps_ach, sin_slope, cos_slope, out)
        trans_out_req = _trans_out_required(veh, whl_kw_req, cur_max_mech_mc_in, mps_prev,
                                            cyc_mps, out)
        cyc_met = trans_out_req <= cur_max_trans_out
    trans_out = trans_out_req if cyc_met else cur_max_trans_out
    return mps_ach, cyc_met, trans_out, _trans_in(veh, trans_out)


@_inline
def _action_split(trans_in, fc_for_traction, cur_max_mech_mc_in, cur_max_mc_out):
    """5. the ACTION modes' split: the motor covers what the engine's share does not, regenerates
    when braking, and absorbs an engine surplus within what it and the battery can take.
    Returns (motor shaft power, engine power for traction, whether it is engine off)."""
    if trans_in <= 0:
        fc_for_traction = 0.0
        mc_mech = -min(cur_max_mech_mc_in, -trans_in)
    else:
        mc_mech = trans_in - fc_for_traction
        if mc_mech < -cur_max_mech_mc_in:
            # The engine would give more than the wheels and the battery can take.
            mc_mech = -cur_max_mech_mc_in
            fc_for_traction = trans_in - mc_mech
        mc_mech = min(mc_mech, cur_max_mc_out)  # only rounding can put it above
    return mc_mech, fc_for_traction, fc_for_traction == 0.0


@_inline
def _battery(veh, dt_s, mode, prev_ess_kwh, mc_mech, aux_from_ess, trans_out, cur_max_fc,
             cur_ess_max_out, high_acc, ess_desired_4fc_eff, ess_accel_regen_dischg):
    """6. battery: the motor's electric power, the battery's output and its charge after the
    step. Returns (motor electric input, battery output, energy content, SOC)."""
    aux_kw = veh.aux_in_kw
    mc_elec = _mc_elec_kw_in(veh, mc_mech)
    if veh.ess_max_kw == 0 or veh.ess_max_kwh == 0:
        ess_out = 0.0
    elif mode != RULE:
        ess_out = mc_elec + aux_from_ess
    elif veh.is_h2fc:
        if trans_out >= 0:
            ess_out = min(max(mc_elec + aux_kw - cur_max_fc, ess_desired_4fc_eff,
                              ess_accel_regen_dischg),
                          cur_ess_max_out, mc_elec + aux_kw)
        else:
            ess_out = mc_elec + aux_kw
    elif high_acc or veh.no_elec_aux:
        ess_out = mc_elec
    else:
        ess_out = mc_elec + aux_kw
    if veh.no_elec_sys:
        ess_kwh = 0.0
    elif ess_out < 0:
        ess_kwh = prev_ess_kwh - ess_out * dt_s / 3.6e3 * veh.ess_eff_sqrt
    else:
        ess_kwh = prev_ess_kwh - ess_out * dt_s / 3.6e3 * (1 / veh.ess_eff_sqrt)
    soc = ess_kwh / veh.ess_max_kwh if veh.ess_max_kwh != 0 else 0.0
    return mc_elec, ess_out, ess_kwh, soc


@_inline
def _engine(veh, dt_s, mode, prev_fc_time_on, fc_for_traction, aux_from_fc, cur_max_fc,
            mc_elec, ess_out, trans_in, mc_mech, high_acc, can_all_elec, fc_forced_on,
            shield_hold, shield_raised):
    """7. engine (`set_fc_power`): its output and how long it has been on. Returns (output,
    time on, forced on)."""
    aux_kw = veh.aux_in_kw
    if veh.fc_max_kw == 0:
        fc_out = 0.0
    elif mode != RULE:
        fc_out = fc_for_traction + aux_from_fc
    elif veh.is_h2fc:
        fc_out = min(cur_max_fc, max(0.0, mc_elec + aux_kw - ess_out))
    elif veh.no_elec_sys or veh.no_elec_aux or high_acc:
        fc_out = min(cur_max_fc, max(0.0, trans_in - mc_mech + aux_kw))
    else:
        fc_out = min(cur_max_fc, max(0.0, trans_in - mc_mech))
    if mode != RULE:
        # A held engine counts as on even in a step where it gives nothing (braking).
        fc_time_on = prev_fc_time_on + dt_s if fc_out > 0 or shield_hold else 0.0
        fc_forced_on = (shield_raised and fc_out > 0) or shield_hold
    # FASTSim tests `fc_kw_out_ach[i] == 0` here before it sets it for step i (it is still 0), so
    # the engine-on timer resets whenever the control could drive electrically and is not forced.
    elif can_all_elec and not fc_forced_on:
        fc_time_on = 0.0
    else:
        fc_time_on = prev_fc_time_on + dt_s
    return fc_out, fc_time_on, fc_forced_on


@_step_jit
def step_one(veh, dt_s, cyc_mps, sin_slope, cos_slope, prev, action, mode, out):
    """Advance one run by one step. `prev`: the row of step i-1; `out`: the row of step i.

    The road slope enters as sin and cos of atan(grade) (`Cycle.sin_slope`, `cos_slope`).

    `action` (ACTION modes): engine power / cycle power, >= 0 (with ENGINE_KW: engine power,
    kW). Ignored in RULE mode.
    The order is FASTSim's `solve_step` (the module docstring); each part is a named helper,
    inlined by numba, so the step costs what one function did.
    """
    soc_prev = prev[SOC]
    mps_prev = prev[MPS_ACH]
    cyc_mph = cyc_mps * _MPH_PER_MPS

    # 1. misc
    high_acc, max_trac_mps = _misc(veh, dt_s, soc_prev, mps_prev, prev[HIGH_ACC_FC_ON])

    # 2. component limits
    (cur_max_fc, cur_ess_max_out, cur_max_ess_chg, cur_max_elec, mc_elec_in_lim, cur_max_mc_out,
     cur_max_mc_elec_in, cur_max_mech_mc_in, cur_max_trac) = _component_limits(
        veh, dt_s, soc_prev, prev[FC_KW_OUT], prev[MC_MECH_KW_OUT], max_trac_mps)
    if mode != RULE:
        aux_from_ess, aux_from_fc, shield_hold, cur_max_mc_out, cur_max_mech_mc_in = \
            _action_limits(veh, dt_s, prev[FC_FORCED_ON], prev[FC_TIME_ON_S], mode, cur_max_fc, cur_ess_max_out, cur_max_ess_chg,
                           cur_max_mc_out, cur_max_mech_mc_in)
        cur_max_trans_out = 0.0  # set in 3, once the engine's share is known
    else:
        aux_from_ess, aux_from_fc, shield_hold = veh.aux_in_kw, 0.0, False
        cur_max_trans_out = _rule_trans_limit(veh, high_acc, cur_max_fc, cur_max_mc_out,
                                              cur_max_elec, cur_max_trac)

    # 3. power demand at the cycle speed
    whl_kw_req = _road_load(veh, dt_s, mps_prev, cyc_mps, sin_slope, cos_slope, out)
    trans_out_req = _trans_out_required(veh, whl_kw_req, cur_max_mech_mc_in, mps_prev, cyc_mps, out)
    trans_in_req = _trans_in(veh, trans_out_req)
    fc_for_traction = 0.0
    shield_raised = False
    if mode != RULE:
        fc_for_traction, shield_raised, cur_max_trans_out = _engine_for_traction(
            veh, action, mode, trans_in_req, cur_max_mc_out, shield_hold, cur_max_fc,
            aux_from_fc, cur_max_trac)

    # 4. achieved speed
    mps_ach, cyc_met, trans_out, trans_in = _achieved_speed(
        veh, dt_s, mps_prev, cyc_mps, sin_slope, cos_slope, trans_out_req, cur_max_trans_out,
        cur_max_mech_mc_in, out)

    # 5. power split
    fc_forced_on = False
    ess_desired_4fc_eff = 0.0
    ess_accel_regen_dischg = 0.0
    if mode != RULE:
        mc_mech, fc_for_traction, can_all_elec = _action_split(
            trans_in, fc_for_traction, cur_max_mech_mc_in, cur_max_mc_out)
    else:
        (mc_mech, fc_forced_on, can_all_elec, ess_desired_4fc_eff,
         ess_accel_regen_dischg) = _rule_split(
            veh, dt_s, cyc_mps, cyc_mph, soc_prev, prev[FC_TIME_ON_S], trans_out, trans_in,
            out[ACCEL_KW], cur_max_fc, cur_ess_max_out, cur_max_ess_chg, cur_max_elec,
            mc_elec_in_lim, cur_max_mc_out, cur_max_mc_elec_in, cur_max_mech_mc_in, cyc_met)
    if veh.mc_max_kw == 0:
        mc_mech = 0.0

    # 6. battery
    mc_elec, ess_out, ess_kwh, soc = _battery(
        veh, dt_s, mode, prev[ESS_KWH], mc_mech, aux_from_ess, trans_out, cur_max_fc,
        cur_ess_max_out, high_acc, ess_desired_4fc_eff, ess_accel_regen_dischg)

    # 7. engine
    fc_out, fc_time_on, fc_forced_on = _engine(
        veh, dt_s, mode, prev[FC_TIME_ON_S], fc_for_traction, aux_from_fc, cur_max_fc, mc_elec,
        ess_out, trans_in, mc_mech, high_acc, can_all_elec, fc_forced_on, shield_hold,
        shield_raised)

    out[MPS_ACH] = mps_ach
    out[SOC] = soc
    out[ESS_KWH] = ess_kwh
    out[ESS_KW_OUT] = ess_out
    out[FC_KW_OUT] = fc_out
    out[FC_KW_IN] = _fc_kw_in(veh, fc_out)
    out[MC_MECH_KW_OUT] = mc_mech
    out[MC_ELEC_KW_IN] = mc_elec
    out[TRANS_KW_OUT] = trans_out
    out[TRANS_KW_IN] = trans_in
    out[TRANS_KW_IN_REQ] = trans_in_req
    out[AUX_KW] = veh.aux_in_kw
    out[CYC_MET] = 1.0 if cyc_met else 0.0
    out[HIGH_ACC_FC_ON] = 1.0 if high_acc else 0.0
    out[FC_TIME_ON_S] = fc_time_on
    out[CAN_PWR_ALL_ELEC] = 1.0 if can_all_elec else 0.0
    out[FC_FORCED_ON] = 1.0 if fc_forced_on else 0.0
    out[CUR_MAX_FC_KW_OUT] = cur_max_fc
    out[CUR_MAX_MC_KW_OUT] = cur_max_mc_out
    out[CUR_MAX_MECH_MC_KW_IN] = cur_max_mech_mc_in
    out[CUR_ESS_MAX_KW_OUT] = cur_ess_max_out
    out[CUR_MAX_ESS_CHG_KW] = cur_max_ess_chg
    out[CUR_MAX_TRANS_KW_OUT] = cur_max_trans_out


@_inline
def _rule_split(veh, dt_s, cyc_mps, cyc_mph, soc_prev, prev_fc_time_on, trans_out, trans_in,
                accel_kw, cur_max_fc, cur_ess_max_out, cur_max_ess_chg, cur_max_elec,
                mc_elec_in_lim, cur_max_mc_out, cur_max_mc_elec_in, cur_max_mech_mc_in, cyc_met):
    """FASTSim's rule-based power split: returns the motor shaft power and the control flags.

    Re-coded from `set_hybrid_cont_calcs`, `set_fc_forced_state`, `set_hybrid_cont_decisions`.
    Roadway charging is absent from every FASTSim vehicle (its limit is always 0) and is dropped.
    """
    aux_kw = veh.aux_in_kw

    # SOC buffers: room kept for regenerating the vehicle's kinetic energy (regen buffer) and
    # charge kept for accelerating (accel buffer), both functions of the cycle speed.
    ess_regen_buff_dischg = 0.0
    max_ess_regen_buff_chg = 0.0
    ess_accel_buff_chg = 0.0
    max_ess_accel_buff_dischg = 0.0
    if veh.no_elec_sys:
        regen_buff_soc = 0.0
        accel_buff_soc = 0.0
    else:
        regen_buff_soc = max(
            (veh.ess_max_kwh * veh.max_soc
             - 0.5 * veh.veh_kg * _pow(cyc_mps, 2.0) * (1.0 / 1000) * (1.0 / 3600)
             * veh.mc_peak_eff * veh.max_regen) / veh.ess_max_kwh,
            veh.min_soc)
        ess_regen_buff_dischg = min(
            cur_ess_max_out,
            max(0.0, (soc_prev - regen_buff_soc) * veh.ess_max_kwh * 3600 / dt_s))
        max_ess_regen_buff_chg = min(
            max(0.0, (regen_buff_soc - soc_prev) * veh.ess_max_kwh * 3.6e3 / dt_s), cur_max_ess_chg)
        buffer_mps = veh.max_accel_buffer_mps
        accel_buff_soc = min(
            max((_pow(buffer_mps, 2.0) - _pow(cyc_mps, 2.0)) / _pow(buffer_mps, 2.0)
                * min(veh.max_accel_buffer_perc_of_useable_soc * (veh.max_soc - veh.min_soc),
                      veh.max_regen_kwh / veh.ess_max_kwh)
                * veh.ess_max_kwh / veh.ess_max_kwh + veh.min_soc,
                veh.min_soc),
            veh.max_soc)
        ess_accel_buff_chg = max(0.0, (accel_buff_soc - soc_prev) * veh.ess_max_kwh * 3.6e3 / dt_s)
        max_ess_accel_buff_dischg = min(
            max(0.0, (soc_prev - accel_buff_soc) * veh.ess_max_kwh * 3600 / dt_s),
            cur_ess_max_out)

    if regen_buff_soc < accel_buff_soc:
        ess_accel_regen_dischg = max(
            min((soc_prev - (regen_buff_soc + accel_buff_soc) / 2) * veh.ess_max_kwh * 3.6e3
                / dt_s, cur_ess_max_out),
            -cur_max_ess_chg)
    elif soc_prev > regen_buff_soc:
        ess_accel_regen_dischg = max(min(ess_regen_buff_dischg, cur_ess_max_out), -cur_max_ess_chg)
    elif soc_prev < accel_buff_soc:
        ess_accel_regen_dischg = max(min(-1.0 * ess_accel_buff_chg, cur_ess_max_out),
                                     -cur_max_ess_chg)
    else:
        ess_accel_regen_dischg = max(min(0.0, cur_ess_max_out), -cur_max_ess_chg)

    # Motor power that would move the engine to its most efficient output.
    fc_kw_gap_fr_eff = abs(trans_out - veh.max_fc_eff_kw)
    if veh.no_elec_sys:
        mc_elec_in_for_max_fc_eff = 0.0
    elif trans_out < veh.max_fc_eff_kw:
        if fc_kw_gap_fr_eff == veh.mc_max_kw:
            mc_elec_in_for_max_fc_eff = -fc_kw_gap_fr_eff / veh.mc_full_eff_array[-1]
        else:
            mc_elec_in_for_max_fc_eff = -fc_kw_gap_fr_eff / _mc_eff_by_out(veh, fc_kw_gap_fr_eff)
    else:
        if fc_kw_gap_fr_eff == veh.mc_max_kw:
            mc_elec_in_for_max_fc_eff = veh.mc_kw_in_array[-1]
        else:
            j = _at_or_below(veh.mc_kw_out_array, min(veh.mc_max_kw - 0.01, fc_kw_gap_fr_eff))
            mc_elec_in_for_max_fc_eff = veh.mc_kw_in_array[j]

    if veh.no_elec_sys or trans_in <= 0:
        elec_kw_req_4ae = 0.0
    elif trans_in == veh.mc_max_kw:
        elec_kw_req_4ae = trans_in / veh.mc_full_eff_array[-1] + aux_kw
    else:
        elec_kw_req_4ae = trans_in / _mc_eff_by_out(veh, trans_in) + aux_kw

    # All-electric if the battery is above the accel buffer and the motor and battery can carry
    # the demand (speed and power thresholds apply when there is an engine). The 1e-6 margins
    # are FASTSim's.
    can_all_elec = (accel_buff_soc < soc_prev
                    and (trans_in - 1e-6) <= cur_max_mc_out
                    and (elec_kw_req_4ae < cur_max_elec or veh.fc_max_kw == 0))
    if veh.fc_max_kw != 0:
        can_all_elec = (can_all_elec and (cyc_mph - 1e-6) <= veh.mph_fc_on
                        and elec_kw_req_4ae <= veh.kw_demand_fc_on)

    # Minimum engine on-time: once on, the engine stays on for min_fc_time_on.
    fc_forced_on = 0 < prev_fc_time_on < veh.min_fc_time_on - dt_s
    if not fc_forced_on or not can_all_elec:
        mc_mech_4forced_fc = 0.0
    elif trans_in < 0:
        mc_mech_4forced_fc = trans_in
    elif veh.max_fc_eff_kw == trans_in:
        mc_mech_4forced_fc = 0.0
    elif veh.idle_fc_kw > trans_in and accel_kw >= 0:
        mc_mech_4forced_fc = trans_in - veh.idle_fc_kw
    elif veh.max_fc_eff_kw > trans_in:
        mc_mech_4forced_fc = 0.0
    else:
        mc_mech_4forced_fc = trans_in - veh.max_fc_eff_kw

    # Battery power the control wants when the engine runs.
    if -mc_elec_in_for_max_fc_eff > 0:
        ess_desired_4fc_eff = -mc_elec_in_for_max_fc_eff * veh.ess_dischg_to_fc_max_eff_perc
    else:
        ess_desired_4fc_eff = -mc_elec_in_for_max_fc_eff * veh.ess_chg_to_fc_max_eff_perc
    ess_cap = min(cur_ess_max_out, veh.mc_max_elec_in_kw + aux_kw, cur_max_mc_elec_in + aux_kw)
    if accel_buff_soc > regen_buff_soc:
        ess_kw_if_fc_req = min(ess_cap, max(-cur_max_ess_chg, ess_accel_regen_dischg))
    elif ess_regen_buff_dischg > 0:
        ess_kw_if_fc_req = min(ess_cap, max(
            -cur_max_ess_chg,
            min(ess_accel_regen_dischg, mc_elec_in_lim + aux_kw,
                max(ess_regen_buff_dischg, ess_desired_4fc_eff))))
    elif ess_accel_buff_chg > 0:
        ess_kw_if_fc_req = min(ess_cap, max(
            -cur_max_ess_chg,
            max(-1 * max_ess_regen_buff_chg, min(-ess_accel_buff_chg, ess_desired_4fc_eff))))
    elif ess_desired_4fc_eff > 0:
        ess_kw_if_fc_req = min(ess_cap, max(
            -cur_max_ess_chg, min(ess_desired_4fc_eff, max_ess_accel_buff_dischg)))
    else:
        ess_kw_if_fc_req = min(ess_cap, max(
            -cur_max_ess_chg, max(ess_desired_4fc_eff, -max_ess_regen_buff_chg)))

    mc_elec_kw_in_if_fc_req = ess_kw_if_fc_req - aux_kw
    if veh.no_elec_sys or mc_elec_kw_in_if_fc_req == 0:
        mc_kw_if_fc_req = 0.0
    elif mc_elec_kw_in_if_fc_req > 0:
        if mc_elec_kw_in_if_fc_req == veh.mc_max_elec_in_kw:
            mc_kw_if_fc_req = mc_elec_kw_in_if_fc_req * veh.mc_full_eff_array[-1]
        else:
            mc_kw_if_fc_req = mc_elec_kw_in_if_fc_req * _mc_eff_by_in(veh, mc_elec_kw_in_if_fc_req)
    else:
        if -mc_elec_kw_in_if_fc_req == veh.mc_max_elec_in_kw:
            mc_kw_if_fc_req = mc_elec_kw_in_if_fc_req / veh.mc_full_eff_array[-1]
        else:
            mc_kw_if_fc_req = mc_elec_kw_in_if_fc_req / _mc_eff_by_in(veh, -mc_elec_kw_in_if_fc_req)

    if cyc_met:
        if veh.is_h2fc:
            min_mc_kw_2help_fc = max(trans_in, -cur_max_mech_mc_in)
        else:
            min_mc_kw_2help_fc = max(trans_in - cur_max_fc, -cur_max_mech_mc_in)
    else:
        min_mc_kw_2help_fc = max(cur_max_mc_out, -cur_max_mech_mc_in)

    if fc_forced_on and can_all_elec and veh.is_hybrid and not veh.is_h2fc:
        mc_mech = mc_mech_4forced_fc
    elif trans_in <= 0:
        regen = -min(cur_max_mech_mc_in, -trans_in)
        if not veh.is_h2fc and veh.fc_max_kw > 0:
            mc_mech = regen if can_all_elec else min(regen, max(-cur_max_fc, mc_kw_if_fc_req))
        else:
            mc_mech = min(regen, -trans_in)
    elif can_all_elec:
        mc_mech = trans_in
    else:
        mc_mech = max(min_mc_kw_2help_fc, mc_kw_if_fc_req)
    return mc_mech, fc_forced_on, can_all_elec, ess_desired_4fc_eff, ess_accel_regen_dischg


# --- drivers -----------------------------------------------------------------------------------

@_jit
def initial_row(veh, init_soc, mps0, row):
    """The state before the first step: SOC and speed set, everything else zero."""
    row[:] = 0.0
    row[SOC] = init_soc
    row[ESS_KWH] = init_soc * veh.ess_max_kwh
    row[MPS_ACH] = mps0
    row[CYC_MET] = 1.0


@_jit
def step_batch(veh, dt_s, cyc_mps, sin_slope, cos_slope, prev, actions, mode, out):
    """Advance B independent runs by one step each; arrays are (B,) or (B, N_SIGNALS)."""
    for b in range(prev.shape[0]):
        step_one(veh, dt_s[b], cyc_mps[b], sin_slope[b], cos_slope[b], prev[b], actions[b], mode,
                 out[b])


@_jit
def cycle_demand_kw(veh, time_s, cyc_mps, sin_slope, cos_slope, demand_kw):
    """The transmission input power each step of the trace asks for ('cycle power', kW), for a
    vehicle on the trace at the step's start and regenerating up to its motor rating: step 3 of
    `step_one` along the cycle itself. demand_kw[0] (no step) is 0."""
    scratch = np.zeros(N_SIGNALS)
    demand_kw[0] = 0.0
    for i in range(1, time_s.size):
        dt_s = time_s[i] - time_s[i - 1]
        whl_kw = _road_load(veh, dt_s, cyc_mps[i - 1], cyc_mps[i], sin_slope[i], cos_slope[i],
                            scratch)
        trans_out = _trans_out_required(veh, whl_kw, veh.mc_max_kw, cyc_mps[i - 1], cyc_mps[i],
                                        scratch)
        demand_kw[i] = _trans_in(veh, trans_out)


@njit(cache=True, error_model="numpy", parallel=True)
def run_batch(veh, time_s, cyc_mps, sin_slope, cos_slope, init_soc, actions, mode, traces):
    """Drive B runs over a whole cycle (T samples); traces[b, i] is the row of step i.

    `actions` is (B, T) in ACTION mode (actions[:, 0] unused) and ignored in RULE mode.
    Runs are spread over the available cores.
    """
    n_runs = traces.shape[0]
    for b in prange(n_runs):
        initial_row(veh, init_soc[b], cyc_mps[0], traces[b, 0])
        for i in range(1, time_s.size):
            step_one(veh, time_s[i] - time_s[i - 1], cyc_mps[i], sin_slope[i], cos_slope[i],
                     traces[b, i - 1], actions[b, i], mode, traces[b, i])


def _note_first_compile() -> None:
    """Say so when the kernels are about to be compiled (the first run after an install, 10-20
    s with no other output): numba keeps them beside this file, so the note comes once."""
    import os
    import sys
    from pathlib import Path

    from hev_rl.progress import enabled

    if os.environ.get("NUMBA_CACHE_DIR") or not enabled():
        return
    if not any((Path(__file__).parent / "__pycache__").glob("physics.step_one-*.nbi")):
        sys.stderr.write("hev-rl: compiling the simulation kernels, once (10-20 s; kept in "
                         "hev_rl/*/__pycache__)\n")


_note_first_compile()
