"""scripts/bench_real.py (issue 38): every learned cell is set beside its references on the same
vehicle and day, the shares and checks are what they say, and the paired comparison pairs cell
by cell (a reference repeated for every seed, so that a learner's seeds are not averaged away)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pandas as pd
import pytest

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


@pytest.fixture(scope="module")
def bench_real():
    sys.path.insert(0, str(SCRIPTS))
    spec = importlib.util.spec_from_file_location("bench_real", SCRIPTS / "bench_real.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    yield module
    sys.path.remove(str(SCRIPTS))


def _row(vehicle, cycle, strategy, fuel, d_soc=0.0, seed=None):
    row = {"vehicle": vehicle, "cycle": cycle, "strategy": strategy, "scored_fuel_kwh": fuel,
           "init_soc": 0.5, "final_soc": 0.5 + d_soc}
    return row if seed is None else {**row, "seed": seed}


def test_cells_are_judged_against_dp_on_their_own_vehicle_and_day(bench_real):
    refs = pd.DataFrame([_row("a", "d1", "dp", 10.0), _row("a", "d2", "dp", 20.0),
                         _row("b", "d1", "dp", 5.0), _row("b", "d2", "dp", 8.0),
                         _row("a", "d1", "aecms_real", 10.5), _row("a", "d2", "aecms_real", 20.2),
                         _row("b", "d1", "aecms_real", 5.1, d_soc=0.03),
                         _row("b", "d2", "aecms_real", 8.2)])
    cells = pd.DataFrame([_row(v, d, "rl_real", fuel, seed=s)
                          for (v, d, s, fuel) in [("a", "d1", 0, 10.2), ("a", "d2", 0, 21.0),
                                                  ("a", "d1", 1, 10.4), ("a", "d2", 1, 20.1),
                                                  ("b", "d1", 0, 5.2), ("b", "d2", 0, 8.1),
                                                  ("b", "d1", 1, 5.05), ("b", "d2", 1, 8.6)]])
    out = bench_real.judge(cells, refs)
    # the reference repeated for each seed of its vehicle: 8 cells of each strategy
    assert (out.strategy == "aecms_real").sum() == 8 and (out.strategy == "rl_real").sum() == 8
    assert "dp" not in set(out.strategy)
    one = out[(out.vehicle == "b") & (out.cycle == "d2") & (out.seed == 1)].set_index("strategy")
    assert one.share_of_dp_pct["rl_real"] == pytest.approx(100 * 8.0 / 8.6)
    assert one.share_of_dp_pct["aecms_real"] == pytest.approx(100 * 8.0 / 8.2)
    assert not one.ok_fuel["rl_real"] and bool(one.ok_fuel["aecms_real"])  # 1.075, 1.025 x DP
    soc = out[(out.vehicle == "b") & (out.cycle == "d1") & (out.strategy == "aecms_real")]
    assert len(soc) == 2 and not soc.ok_soc.any()  # ended 0.03 off, on both seeds' rows

    line = bench_real.compare(out, "rl_real", "aecms_real")
    rl = out[out.strategy == "rl_real"].sort_values(["vehicle", "seed", "cycle"])
    ae = out[out.strategy == "aecms_real"].sort_values(["vehicle", "seed", "cycle"])
    diff = rl.share_of_dp_pct.to_numpy() - ae.share_of_dp_pct.to_numpy()
    assert f"over 8 cells: {diff.mean():+.3f} points" in line
    assert f"above in {int((diff > 0).sum())}" in line


def test_soc_check_is_about_the_start_or_where_dp_cannot_about_dp_end(bench_real):
    """The stated fallback of the SOC check (bench_cs.soc_target), in both benches: within 0.02
    of the start; where DP's own run ends beyond that (cannot balance the cell), within 0.02 of
    DP's end."""
    refs = pd.DataFrame([_row("a", "d1", "dp", 10.0, d_soc=0.045), _row("a", "d2", "dp", 20.0,
                                                                          d_soc=0.004)])
    cells = pd.DataFrame([_row("a", d, "rl_real", 11.0, d_soc=x, seed=s)
                          for s, (d, x) in enumerate([("d1", 0.030), ("d1", 0.062), ("d1", 0.070),
                                                      ("d1", 0.0), ("d2", 0.030),
                                                      ("d2", -0.019)])])
    out = bench_real.judge(cells, refs).sort_values("seed")
    assert out.ok_soc.tolist() == [True, True, False, False, False, True]

    bench_cs = sys.modules["bench_cs"]
    wide_refs = pd.DataFrame([{**_row("a", d, s, 9.0 if s == "dp" else 12.0,
                                      d_soc=0.045 if (s, d) == ("dp", "d1") else 0.0),
                               "max_speed_miss_mps": 0.0, "starts_per_km": 1.0}
                              for s in ("dp", "rule", "ecms", "aecms") for d in ("d1", "d2")])
    cs_cells = cells.drop(columns="strategy").assign(max_speed_miss_mps=0.0, starts_per_km=1.0)
    judged = bench_cs.judge(cs_cells, wide_refs).sort_values("seed")
    assert judged.ok_soc.tolist() == [True, True, False, False, False, True]
    assert "SOC: 4 of 6 runs end beyond 0.02 of their start; 3 fail the check" in (
        bench_cs.soc_summary(judged))
    assert "a d1 +0.0450" in bench_cs.soc_summary(judged)
