"""Mutation check of the learner's tests (issue 12): break the code on purpose, one change at a
time, and see that a default-run test fails.

    python tests/mutants.py [NAME ...]        (all mutants, or the named ones)
    python tests/mutants.py NAME ... --tests tests/test_agent.py::test_x   (these tests only)

Each mutant is an exact text replacement in one file of a scratch copy of the checkout (the
package, conf/, tests/ and pyproject.toml, under a temporary folder); a pattern that is not found
exactly once stops the script, so a mutant can never silently test nothing. The copy is put first
on PYTHONPATH (ahead of the editable install; subprocesses started by the tests inherit it), the
mutant's test files are run with the default selection (`-m 'not slow'`) and `-x`, and the mutant
is KILLED if a test fails, SURVIVED if all pass. The unmutated copy runs all those tests first:
a test that fails there makes the results meaningless, and the script says so and stops.
Prints one line per mutant and a summary; exit status 1 if any mutant survived.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COPIED = ("hev_rl", "conf", "tests", "scripts", "pyproject.toml")


@dataclass(frozen=True)
class Mutant:
    name: str
    file: str          # relative to the checkout
    old: str           # exact text, present once
    new: str
    tests: tuple[str, ...]  # test files or node ids
    why: str


LEARNER = ("tests/test_learner.py", "tests/test_agent.py")
LOOP = ("tests/test_train_loop.py",)
MUTANTS = [
    # --- the list ---
    Mutant("actor_minimises_q", "hev_rl/agent/ddpg.py",
           "actor_loss = -self.critic(obs, policy_u).mean()",
           "actor_loss = self.critic(obs, policy_u).mean()", LEARNER,
           "the actor minimising Q instead of maximising it"),
    Mutant("td_target_without_bootstrap", "hev_rl/agent/ddpg.py",
           "target_q = reward + discount * not_done * next_q", "target_q = reward + 0 * next_q",
           LEARNER, "the TD target without gamma x Q'(s', mu'(s'))"),
    Mutant("truncation_stored_as_termination", "hev_rl/agent/nstep.py",
           "        ready = []\n",
           "        ready = []\n        terminated = terminated or truncated\n", LOOP,
           "the end of a cycle stored as a termination"),
    Mutant("critic_loss_unweighted", "hev_rl/agent/ddpg.py",
           "critic_loss = critic_loss + (weight * error.pow(2)).mean()",
           "critic_loss = critic_loss + (error.pow(2)).mean()", LEARNER,
           "the critic loss without importance weights"),
    Mutant("priorities_never_updated", "hev_rl/train.py",
           'self.buffer.update_priorities(batch.index, out["td_error"])', "pass", LOOP,
           "the loop never hands the TD errors to the buffer"),
    Mutant("shield_fills_150_percent", "hev_rl/sim/physics.py",
           "fc_floor = motor_short_kw", "fc_floor = 1.5 * motor_short_kw",
           ("tests/test_shield.py",), "the shield filling 50 % more than the motor's shortfall"),
    Mutant("tune_miss_penalty_sign", "hev_rl/tune.py",
           "penalised = energy + float(cfg.tune.miss_penalty_kwh_per_mps) * excess",
           "penalised = energy - float(cfg.tune.miss_penalty_kwh_per_mps) * excess",
           ("tests/test_tune.py::test_score_on_a_hand_made_evaluation_and_monotone_in_the_miss",),
           "the tuning score's miss penalty sign"),
    Mutant("sigint_raises_mid_step", "hev_rl/train.py",
           "self._installed = threading.current_thread() is threading.main_thread()",
           "self._installed = False", LOOP,
           "a real SIGINT raising where it lands (mid-step, mid-update), as before the fix"),
    Mutant("round_trip_without_optimisers", "hev_rl/agent/ddpg.py",
           '        self.actor_opt.load_state_dict(state["actor_opt"])\n'
           '        self.critic_opt.load_state_dict(state["critic_opt"])\n', "", LEARNER,
           "the state round trip not restoring the optimisers"),
    Mutant("round_trip_without_actor", "hev_rl/agent/ddpg.py",
           '        self.actor.load_state_dict(state["actor"])\n', "", LEARNER,
           "the state round trip not restoring the actor"),
    Mutant("dropout_on_the_input_only", "hev_rl/agent/networks.py",
           "            return k < len(self.layers) - 1\n",
           "            return k < 1\n", LEARNER,
           "'dropout before each hidden layer' with dropout on the input only"),
    # --- the explicit-gradient update (the default path; autograd is its reference) ---
    Mutant("explicit_critic_grad_unweighted", "hev_rl/agent/ddpg.py",
           "grad_q = -((torch.ones(()).expand(n) / n * weight) * (2.0 * error))",
           "grad_q = -((torch.ones(()).expand(n) / n) * (2.0 * error))", LEARNER,
           "the explicit critic gradient without importance weights"),
    Mutant("explicit_backward_ignores_dropout", "hev_rl/agent/networks.py",
           "                grad = grad * tape.masks[k]\n", "                pass\n", LEARNER,
           "the explicit backward not passing the gradient through the dropout masks"),
    Mutant("explicit_actor_ignores_tanh", "hev_rl/agent/networks.py",
           "grad = torch.ops.aten.tanh_backward(grad_u, tape.outputs[-1])", "grad = grad_u",
           LEARNER, "the explicit actor gradient skipping the tanh's derivative"),
    Mutant("explicit_actor_descends_q", "hev_rl/agent/ddpg.py",
           "torch.full((), -1.0).expand(n) / n", "torch.full((), 1.0).expand(n) / n", LEARNER,
           "the explicit actor gradient minimising Q"),
    # --- more ---
    Mutant("target_uses_online_actor", "hev_rl/agent/ddpg.py",
           "next_u = self.actor_target(next_obs)", "next_u = self.actor(next_obs)", LEARNER,
           "the TD target from the online actor"),
    Mutant("reward_scale_dropped", "hev_rl/agent/ddpg.py",
           "reward = torch.as_tensor(batch.reward) * self.reward_scale",
           "reward = torch.as_tensor(batch.reward)", LEARNER, "the reward scale not applied"),
    Mutant("target_dropout_ignored", "hev_rl/agent/ddpg.py",
           "target.set_dropout(self.target_dropout)", "target.set_dropout(False)", LEARNER,
           "agent.target_dropout without effect"),
    Mutant("per_alpha_ignored", "hev_rl/agent/replay.py",
           "+ self.eps) ** self.alpha", "+ self.eps) ** 1.0",
           ("tests/test_learner.py", "tests/test_replay.py"), "priorities not raised to alpha"),
    Mutant("per_weights_not_normalised", "hev_rl/agent/replay.py",
           "(weight / weight.max()).astype(np.float32)", "weight.astype(np.float32)",
           ("tests/test_learner.py", "tests/test_replay.py"), "importance weights not normalised"),
    Mutant("per_tree_not_updated", "hev_rl/agent/replay.py",
           "        self.tree.update(index, priority)\n", "", ("tests/test_learner.py",) + LOOP,
           "update_priorities leaving the tree as it was"),
    Mutant("hold_floor_150_percent", "hev_rl/sim/physics.py",
           "fc_floor = max(fc_floor, min(trans_in_req, veh.max_fc_eff_kw))",
           "fc_floor = max(fc_floor, min(trans_in_req, 1.5 * veh.max_fc_eff_kw))",
           ("tests/test_shield.py",), "the hold's floor 50 % above max_fc_eff_kw"),
    Mutant("grad_clip_ignored", "hev_rl/agent/ddpg.py", "if scale < 1.0:", "if False:",
           LEARNER + LOOP, "agent.grad_clip without effect"),
    Mutant("ou_noise_without_mean_reversion", "hev_rl/agent/noise.py",
           "self.state = self.state - self.theta * self.state + self.sigma",
           "self.state = self.state + self.sigma", LEARNER + LOOP, "OU noise as a random walk"),
    Mutant("action_prior_wrong_sign", "hev_rl/agent/ddpg.py",
           "policy_u - self.action_prior).pow(2).mean()",
           "policy_u + self.action_prior).pow(2).mean()", LEARNER,
           "the action prior pulling toward -prior"),
    Mutant("updates_per_step_ignored", "hev_rl/train.py",
           "for _ in range(settings.updates_per_step):", "for _ in range(1):", LOOP,
           "agent.updates_per_step without effect"),
    Mutant("uniform_replay_is_prioritized", "hev_rl/agent/settings.py",
           "    if replay.type == \"uniform\":\n        return ReplayBuffer(",
           "    if replay.type == \"uniform\":\n        return PrioritizedReplayBuffer(",
           LOOP, "agent.replay.type=uniform training on PER (the call fails or samples PER)"),
    Mutant("resume_without_torch_rng", "hev_rl/train.py",
           '    torch.set_rng_state(state["torch_rng"])\n', "", LOOP,
           "a resumed run drawing other dropout masks"),
    Mutant("tune_ctrl_c_is_a_failed_trial", "hev_rl/tune.py",
           "        raise KeyboardInterrupt from None\n", "        raise\n",
           ("tests/test_tune.py::test_ctrl_c_in_a_trial_stops_the_study",),
           "Ctrl-C in a trial recorded as one failed trial, the study going on (before the fix)"),
    Mutant("soc_correction_branches_swapped", "hev_rl/sim/drive.py",
           "delta_soc * np.where(delta_soc >= 0, gain, loss)",
           "delta_soc * np.where(delta_soc >= 0, loss, gain)",
           ("tests/test_soc_corrected.py",), "SOC gain priced as a loss and back"),
    Mutant("soc_correction_engine_never_ran", "hev_rl/sim/drive.py",
           "t[..., P.FC_KW_IN], np.full(n, veh.fc_peak_eff))",
           "t[..., P.FC_KW_IN], np.full(n, 0.5 * veh.fc_peak_eff))",
           ("tests/test_soc_corrected.py",), "the engine-never-ran efficiency (PHEV branch)"),
    # --- issue 11: the kinetic SOC reference (reward.soc_ref_kinetic) ---
    Mutant("kinetic_reference_raised", "hev_rl/powersplit/reward.py",
           "ref = ref - self.kinetic_soc_per_mps2 * np.square(speed_mps)",
           "ref = ref + self.kinetic_soc_per_mps2 * np.square(speed_mps)", ("tests/test_cs.py",),
           "the kinetic term raising the SOC target at speed instead of lowering it"),
    Mutant("kinetic_reference_at_step_end", "hev_rl/powersplit/reward.py",
           "s = self.equivalence(prev[:, P.SOC], soc_ref, prev[:, P.MPS_ACH], soc_integral)",
           "s = self.equivalence(prev[:, P.SOC], soc_ref, rows[:, P.MPS_ACH], soc_integral)",
           ("tests/test_cs.py",),
           "the kinetic term read at the step's end speed (unknown when the split is chosen)"),
    Mutant("kinetic_fit_ignores_the_reference", "hev_rl/resolve.py",
           "s0, _, _, _ = bisect_equivalence(problem, reference, mean_soc, float(reference.mean()),",
           "s0, _, _, _ = bisect_equivalence(problem, reference, mean_soc, float(soc_ref),",
           ("tests/test_cs.py",), "the fit holding the mean SOC at the standing target"),
    # reward.electric_baseline (issue 15, fifth round)
    Mutant("baseline_sign_flipped", "hev_rl/powersplit/reward.py",
           "equivalent_kw = equivalent_kw - price * electric_battery_kw",
           "equivalent_kw = equivalent_kw + price * electric_battery_kw",
           ("tests/test_electric_baseline.py",), "the electric price added instead of taken off"),
    Mutant("baseline_drops_regen", "hev_rl/powersplit/reward.py",
           "regen_kw = np.minimum(demand_kw, 0.0) * eff_one_way",
           "regen_kw = 0.0 * demand_kw", ("tests/test_electric_baseline.py",),
           "braking's charge left out of the electric estimate"),
    Mutant("baseline_unpriced", "hev_rl/powersplit/reward.py",
           "equivalent_kw - price * electric_battery_kw", "equivalent_kw - electric_battery_kw",
           ("tests/test_trip_experiment.py",), "the baseline's battery kW not priced at s"),
    Mutant("baseline_next_step_demand", "hev_rl/powersplit/episodes.py",
           "demand = self.next_demand_kw()[runs] if self.reward.baseline_veh is not None else None",
           "demand = np.array([self.demand_kw[b][min(self.index[b] + 2, len(self.demand_kw[b])"
           " - 1)] for b in range(self.n_runs)])[runs]", ("tests/test_trip_experiment.py",),
           "the baseline read at the next step's cycle power"),
    Mutant("baseline_with_gamma", "hev_rl/resolve.py",
           'if (cfg.reward.get("electric_baseline", False) and gamma != 0',
           'if (cfg.reward.get("electric_baseline", False) and gamma > 1',
           ("tests/test_electric_baseline.py",), "a state-only reward term allowed with gamma > 0"),
    # reward.soc_integral, env.observe_soc_integral (issue 25)
    Mutant("integral_sign_flipped", "hev_rl/powersplit/reward.py",
           "s = s + self.integral_gain * np.asarray(soc_integral) / self.soc_window",
           "s = s - self.integral_gain * np.asarray(soc_integral) / self.soc_window",
           ("tests/test_trip_experiment.py",), "the integral pushing s the wrong way"),
    Mutant("integral_at_the_steps_start", "hev_rl/powersplit/episodes.py",
           "shortfall = self.trip_reference(b, i) - self.traces[b][i][P.SOC]",
           "shortfall = self.trip_reference(b, i - 1) - self.traces[b][i - 1][P.SOC]",
           ("tests/test_trip_experiment.py",), "the integral summing each step's start"),
    Mutant("integral_never_reset", "hev_rl/powersplit/episodes.py",
           "        self.index[b] = 0\n        self.soc_integral[b] = 0.0\n",
           "        self.index[b] = 0\n", ("tests/test_trip_integral.py",),
           "an episode starting with the last one's integral"),
    Mutant("integral_not_restored", "hev_rl/powersplit/episodes.py",
           'self.soc_integral[b] = float(state.get("soc_integral", 0.0))',
           "self.soc_integral[b] = 0.0", ("tests/test_trip_integral.py",),
           "a run resumed mid-trip with its integral lost"),
    Mutant("trip_line_start_not_restored", "hev_rl/powersplit/episodes.py",
           'self.trip_ref_start[b] = float(state.get("trip_ref_start", self.traces[b][0][P.SOC]))',
           "self.trip_ref_start[b] = float(self.traces[b][0][P.SOC])",
           ("tests/test_trip_integral.py",), "a run resumed mid-trip on a line without its offset"),
    Mutant("integral_feature_sign", "hev_rl/powersplit/observation.py",
           "features.append(-episodes.soc_integral[b] / self.soc_band_halfwidth)",
           "features.append(episodes.soc_integral[b] / self.soc_band_halfwidth)",
           ("tests/test_trip_experiment.py",), "the feature of the wrong sign"),
    Mutant("switch_sign_flipped", "hev_rl/agent/ddpg.py",
           "better = self._q_numpy(obs, alt) > self._q_numpy(obs, u)",
           "better = self._q_numpy(obs, alt) < self._q_numpy(obs, u)",
           ("tests/test_switch_action.py",), "the switch taken where the critic rates it lower"),
    Mutant("switch_stale_critic", "hev_rl/agent/networks.py",
           "        weights = _numpy_weights(self.layers)\n\n        def q(",
           "        weights = [(w.copy(), b.copy()) for w, b in _numpy_weights(self.layers)]"
           "\n\n        def q(",
           ("tests/test_switch_action.py",), "the switch reading the critic's initial weights"),
    Mutant("switch_no_check", "hev_rl/agent/settings.py",
           "        if switch is not None and not (",
           "        if False and not (",
           ("tests/test_switch_action.py",), "no check of agent.switch_action"),
    Mutant("switch_not_in_training", "hev_rl/train.py",
           "return np.clip(agent.act(obs)[0] + noise(), -1.0, 1.0)",
           "return np.clip(agent._act_numpy(np.atleast_2d(obs))[0] + noise(), -1.0, 1.0)",
           ("tests/test_switch_action.py",), "training exploring around the actor, unswitched"),
    Mutant("config_null_refused", "hev_rl/config.py",
           " or (values is None and base is None):", ":",
           ("tests/test_switch_action.py",), "a preset's number not turned back off with null"),
    Mutant("config_null_anywhere", "hev_rl/config.py",
           " or (values is None and base is None):", " or values is None:",
           ("tests/test_switch_action.py",), "null taken for a key that is never null"),
    # --- agent.flush_subnormals and the gradients written into Adam's flat buffer ---
    Mutant("flush_ignored", "hev_rl/agent/ddpg.py",
           "with flushed_subnormals(self.flush_subnormals):", "with flushed_subnormals(False):",
           ("tests/test_subnormals.py",), "the update in IEEE arithmetic whatever the option"),
    Mutant("flush_always", "hev_rl/agent/ddpg.py",
           "self.flush_subnormals = cfg.flush_subnormals",
           "self.flush_subnormals = True", ("tests/test_subnormals.py",),
           "agent.flush_subnormals=false not honoured"),
    Mutant("flush_not_restored", "hev_rl/agent/subnormals.py",
           "    finally:\n        torch.set_flush_denormal(False)",
           "    finally:\n        pass", ("tests/test_subnormals.py",),
           "the thread left flushing after the update (the simulator and scoring too)"),
    Mutant("flush_overrides_caller", "hev_rl/agent/subnormals.py",
           "if not enabled or flushing() or not torch.set_flush_denormal(True):",
           "if not enabled or not torch.set_flush_denormal(True):", ("tests/test_subnormals.py",),
           "a flush mode the caller had set turned off on leaving"),
    Mutant("bias_grads_not_written", "hev_rl/agent/networks.py",
           "            torch.sum(grad, 0, out=out[2 * k + 1])\n", "", LEARNER,
           "the explicit backward not writing the biases' gradients into Adam's buffer"),
    # --- issue 26: vehicle files, the DP's end-SOC price and its wider band, the HEV start ---
    Mutant("vehicle_yaml_arrays_ignored", "hev_rl/sim/vehicle_file.py",
           'value = raw["data"] if isinstance(raw, dict) and "data" in raw else raw',
           "value = raw", ("tests/test_vehicle_file.py",),
           "a YAML vehicle's arrays ({v, dim, data}) not read"),
    Mutant("vehicle_legacy_names_ignored", "hev_rl/sim/vehicle_file.py",
           'return _legacy_names().get(name.replace(" ", "_"), name)', "return name",
           ("tests/test_vehicle_file.py",), "FASTSim's legacy camelCase names not translated"),
    Mutant("dp_end_soc_unpriced", "hev_rl/optimal/problem.py",
           "return -change * np.where(change >= 0, gain, loss)", "return 0.0 * change",
           ("tests/test_optimal.py",), "the DP's end SOC not priced as the correction prices it"),
    Mutant("dp_prices_never_settled", "hev_rl/optimal/dp.py",
           "        if settled or solves == PRICE_SOLVES:", "        if True:",
           ("tests/test_optimal.py",), "the DP keeping its first guess of the end SOC's prices"),
    Mutant("dp_band_never_widened", "hev_rl/optimal/dp.py",
           "            and abs(_end_soc(solution) - problem.init_soc) > tol + 1e-9):",
           "            and False):", ("tests/test_optimal.py",),
           "the DP held at cs_soc_tol where no run can end there"),
    Mutant("hev_starts_at_min_soc", "hev_rl/sim/drive.py",
           'if veh.powertrain == "HEV" or veh.max_soc - veh.min_soc < 2 * cs_soc_margin:',
           "if veh.max_soc - veh.min_soc < 2 * cs_soc_margin:", ("tests/test_optimal.py",),
           "an HEV's charge-sustaining start at min_soc + 0.05, where no run ends balanced"),
    # --- issue 25: A-ECMS, n-step returns, the residual policy ---
    Mutant("aecms_picks_the_dearest", "hev_rl/optimal/kernels.py",
           "            if cost < least:\n                least = cost\n                best[b] = k",
           "            if cost > least or k == 0:\n                least = cost\n"
           "                best[b] = k", ("tests/test_aecms.py",),
           "A-ECMS's step taking the candidate of most equivalent fuel"),
    Mutant("aecms_battery_unpriced", "hev_rl/optimal/kernels.py",
           "cost = step_cost_kj(out, cyc_mps[b], dt_s[b], s[b], miss_price_kj_per_mps)",
           "cost = step_cost_kj(out, cyc_mps[b], dt_s[b], 0.0, miss_price_kj_per_mps)",
           ("tests/test_aecms.py",), "A-ECMS's step pricing fuel alone"),
    Mutant("nstep_discount_one_short", "hev_rl/agent/nstep.py",
           "self.gamma ** len(rewards)", "self.gamma ** (len(rewards) - 1)",
           ("tests/test_nstep.py",), "an m-step return bootstrapped at gamma^(m-1)"),
    Mutant("nstep_ignores_the_cycle_end", "hev_rl/agent/nstep.py",
           "        if terminated or truncated:\n            while self.window:",
           "        if terminated:\n            while self.window:", ("tests/test_nstep.py",),
           "n-step windows carried across a cycle's end into the next episode"),
    Mutant("target_discount_ignored", "hev_rl/agent/ddpg.py",
           "discount = self.gamma if batch.discount is None else torch.as_tensor(batch.discount)",
           "discount = self.gamma", ("tests/test_nstep.py",),
           "the critic's target at gamma whatever each transition's own discount"),
    Mutant("residual_correction_ignored", "hev_rl/powersplit/actions.py",
           "episodes.equivalence()\n"
           "                                   + self.setup.env.residual_s_range * correction)",
           "episodes.equivalence())", ("tests/test_nstep.py",),
           "the residual policy's u not reaching A-ECMS's s"),
    Mutant("baseline_s0_at_the_steps_s", "hev_rl/powersplit/reward.py",
           "if self.baseline_at_s0 else s)", "if False else s)",
           ("tests/test_electric_baseline.py",),
           "electric_baseline_price=s0 pricing the baseline at the step's own s"),
    Mutant("adam_reads_its_buffer_always", "hev_rl/agent/adam.py",
           "grad = self.grad if grads is self.grad_views else flat_gradient(grads)",
           "grad = self.grad", LEARNER,
           "Adam stepping on its own buffer when handed other gradients (autograd's)"),
    # --- issue 28: transfer's references and spread, the env's A-ECMS cost, the ablation ---
    Mutant("reference_key_ignores_the_trace", "hev_rl/transfer.py",
           "for array in (cyc.time_s, cyc.speed_mps, cyc.grade):", "for array in ():",
           ("tests/test_transfer.py",), "a DP of another trace reused for a cycle of its name"),
    Mutant("spread_of_the_final_policy_everywhere", "hev_rl/transfer.py",
           '"q_std": q_std.get(strategy, np.nan)', '"q_std": q_std.get("rl_final", np.nan)',
           ("tests/test_transfer.py",), "one checkpoint's spread written for every strategy"),
    Mutant("aecms_cost_not_resolved", "hev_rl/resolve.py",
           "    reward = resolve_reward(veh, cyc, reward_cfg, env, start_soc(veh, cyc, env))",
           "    reward = group_defaults(\"reward\", reward_cfg)",
           ("tests/test_aecms.py",), "experiment=cs_residual's reward reaching the core unresolved"),
    Mutant("aecms_cost_keeps_the_presets_k", "hev_rl/resolve.py",
           "                   soc_feedback=calib.soc_feedback, soc_ref_kinetic=calib.soc_ref_kinetic)",
           "                   soc_ref_kinetic=calib.soc_ref_kinetic)",
           ("tests/test_aecms.py",), "A-ECMS's cost with the preset's k instead of its own"),
    Mutant("ablation_verdict_inverted", "scripts/ablate.py",
           'return "supported" if (low > 0) == (sign > 0) else "reversed"',
           'return "supported" if (low > 0) != (sign > 0) else "reversed"',
           ("tests/test_ablate.py",), "a claim read against its sign"),
    Mutant("ablation_scores_the_training_cycle", "scripts/ablate.py",
           "    chosen = cells[cells.scored == scored]", "    chosen = cells",
           ("tests/test_ablate.py",), "the training cycle counted among the transfer cycles"),
    Mutant("ablation_unpaired", "scripts/ablate.py",
           'diff = strata(shares[variant] - shares["lead"])',
           'diff = strata(shares[variant] - shares["lead"].sample(frac=1, random_state=1)'
           '.to_numpy())',
           ("tests/test_ablate.py",), "the variant's runs set against other runs of the lead"),
    Mutant("gps_dropout_filled_with_zeros", "hev_rl/sim/real.py",
           "out_v.append(v0 + (v1 - v0) * inner / gap_s)", "out_v.append(0.0 * inner)",
           ("tests/test_real.py",), "a GPS dropout while moving filled as a stop"),
    Mutant("gps_key_off_kept_whole", "hev_rl/sim/real.py",
           "                shift_s += removed\n", "",
           ("tests/test_real.py",), "a key-off's hours parked left in the trace"),
    Mutant("gps_dips_kept", "hev_rl/sim/real.py", "        if peak or dip:", "        if peak:",
           ("tests/test_real.py",), "a spike downwards left in the trace"),
    Mutant("split_mixes_a_vehicle", "hev_rl/sim/real.py",
           "        split[target].extend(by_vehicle[vehicle])",
           "        split[target].extend(by_vehicle[vehicle][:1])\n"
           "        split[\"train\"].extend(by_vehicle[vehicle][1:])",
           ("tests/test_real.py",), "a vehicle's days spread over two splits"),
    Mutant("episodes_from_every_split", "hev_rl/sim/augment.py",
           "        names = split_days(str(split))",
           "        names = sum((split_days(s) for s in (\"train\", \"test\")), [])",
           ("tests/test_real.py",), "training episodes drawn from test days too"),
    Mutant("s0_bracket_never_extended", "hev_rl/controllers/aecms.py",
           "    if any(e.size for e in extra):", "    if False:",
           ("tests/test_aecms.py",), "the s0 fit stopped at its bracket's edge"),
    Mutant("s0_extended_on_the_wrong_side", "hev_rl/controllers/aecms.py",
           "        low_short = any(v[0] >= goal", "        low_short = any(v[-1] < goal",
           ("tests/test_aecms.py",), "the bracket extended below where the root lies above"),
    Mutant("tolerance_never_widened", "hev_rl/controllers/aecms.py",
           '        tol = float(settings["soc_tolerance_widening"]) * float(worst_d_soc.min())',
           "        pass", ("tests/test_aecms.py",), "the least miss kept whatever its fuel"),
    Mutant("tolerance_always_widened", "hev_rl/controllers/aecms.py",
           "    if worst_d_soc.min() > tol:", "    if True:",
           ("tests/test_aecms.py",), "the tolerance widened though a setting holds it"),
]


def scratch_copy(dest: Path) -> None:
    for name in COPIED:
        src = ROOT / name
        if src.is_dir():
            # copy2 keeps modification times: numba's caches of unchanged files stay valid
            shutil.copytree(src, dest / name, copy_function=shutil.copy2,
                            ignore=shutil.ignore_patterns(".pytest_cache", "*.egg-info"))
        else:
            shutil.copy2(src, dest / name)


def apply(mutant: Mutant, dest: Path) -> None:
    path = dest / mutant.file
    text = path.read_text()
    count = text.count(mutant.old)
    if count != 1:
        raise SystemExit(f"error: mutant {mutant.name}: pattern found {count} times in "
                         f"{mutant.file} (need exactly 1): {mutant.old!r}")
    path.write_text(text.replace(mutant.old, mutant.new))


def run_tests(copy: Path, tests: tuple[str, ...]) -> tuple[int, str, float]:
    env = {**os.environ, "PYTHONPATH": str(copy), "HEV_RL_CONF": str(copy / "conf")}
    check = subprocess.run([sys.executable, "-c", "import hev_rl; print(hev_rl.__file__)"],
                           cwd=copy, env=env, capture_output=True, text=True)
    if not check.stdout.strip().startswith(str(copy)):
        raise SystemExit(f"error: the scratch copy is not what gets imported: {check.stdout}"
                         f"{check.stderr}")
    start = time.perf_counter()
    # One process (-n 0): with xdist, -x ends in an interrupt (exit 2) rather than a failure.
    proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-n", "0", "-p",
                           "no:cacheprovider", *tests], cwd=copy, env=env, capture_output=True,
                          text=True)
    return proc.returncode, proc.stdout + proc.stderr, time.perf_counter() - start


def first_failure(output: str) -> str:
    match = re.search(r"^FAILED (\S+)", output, re.MULTILINE)
    if match:
        return match.group(1)
    match = re.search(r"^ERROR (\S+)", output, re.MULTILINE)
    return match.group(1) if match else "?"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="mutants to run (default: all)")
    parser.add_argument("--tests", nargs="+", default=None,
                        help="run these test files or node ids against every chosen mutant "
                             "instead of each mutant's own (to show which test kills it)")
    args = parser.parse_args()
    known = {m.name: m for m in MUTANTS}
    unknown = [n for n in args.names if n not in known]
    if unknown:
        print(f"error: unknown mutant(s) {unknown}; allowed: {', '.join(known)}", file=sys.stderr)
        return 2
    chosen = [known[n] for n in args.names] if args.names else MUTANTS
    if args.tests:
        chosen = [replace(m, tests=tuple(args.tests)) for m in chosen]
    with tempfile.TemporaryDirectory(prefix="hev_rl_mutants_") as tmp:
        base = Path(tmp) / "base"
        scratch_copy(base)
        for mutant in chosen:  # every pattern is checked before anything runs
            apply(mutant, Path(shutil.copytree(base, Path(tmp) / "check", dirs_exist_ok=True,
                                               copy_function=shutil.copy2)))
            shutil.rmtree(Path(tmp) / "check")
        print(f"{len(chosen)} mutants; tests run with the default selection and -x")
        selection = tuple(sorted({test for m in chosen for test in m.tests}))
        code, output, seconds = run_tests(base, selection)
        if code != 0:
            print(output[-3000:])
            raise SystemExit("error: the unmutated code fails its tests")
        print(f"baseline  passes  {' '.join(selection)} ({seconds:.0f} s)", flush=True)
        survived = 0
        for mutant in chosen:
            copy = Path(tmp) / mutant.name
            shutil.copytree(base, copy, copy_function=shutil.copy2)
            apply(mutant, copy)
            code, output, seconds = run_tests(copy, mutant.tests)
            if code == 1:
                verdict = f"KILLED    {mutant.name:36s} by {first_failure(output)}"
            elif code == 0:
                verdict = f"SURVIVED  {mutant.name:36s} ({' '.join(mutant.tests)} all pass)"
                survived += 1
            else:
                print(output[-3000:])
                raise SystemExit(f"error: pytest exit status {code} on mutant {mutant.name}")
            print(f"{verdict} [{seconds:.0f} s] - {mutant.why}", flush=True)
            shutil.rmtree(copy)
    print(f"{len(chosen) - survived} of {len(chosen)} killed, {survived} survived")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
