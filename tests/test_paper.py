"""The reproduced Table II: the paper's layout, our numbers beside the paper's."""

from __future__ import annotations

import itertools

import pandas as pd

from hev_rl.paper import PAPER_TABLE_2, TABLE_CYCLES, VEHICLES, paper_value, table2_markdown


def synthetic_table() -> pd.DataFrame:
    rows = []
    for k, (vehicle, cycle) in enumerate(itertools.product(VEHICLES, ("wltp_c3", "udds", "hwfet",
                                                                      "nedc", "us06"))):
        for strategy, energy in (("rule", 3.0 + k), ("rl_final", 2.5 + k), ("dp", 2.0 + k)):
            rows.append({"vehicle": vehicle, "cycle": cycle, "strategy": strategy,
                         "total_kwh": energy, "final_soc": 0.5, "max_speed_miss_mps": 0.0,
                         "soc_corrected_fuel_kwh": energy * 3})
    return pd.DataFrame(rows)


def test_table_has_every_vehicle_and_cycle_with_the_papers_numbers_beside_ours():
    markdown = table2_markdown(synthetic_table())
    lines = markdown.splitlines()
    header = next(line for line in lines if line.startswith("| Cycle |"))
    assert header.count("rule ") == 5 and header.count("RL ") == 5
    rows = {line.split("|")[1].strip(): line for line in lines if line.startswith("| ")}
    for cycle, title in zip(TABLE_CYCLES, ("WLTP_C3", "UDDS", "HWFET"), strict=True):
        cells = [c.strip() for c in rows[title].split("|")[2:-1]]
        assert len(cells) == 10
        for j, vehicle in enumerate(VEHICLES):
            assert cells[j].endswith(f"({paper_value('rule', cycle, vehicle):.2f})")
            assert cells[5 + j].endswith(f"({paper_value('rl', cycle, vehicle):.2f})")
    # the detail table: 5 vehicles x 5 cycles, with the DP and RL's share of the optimum
    detail = [line for line in lines if line.startswith("| ") and "%" in line]
    assert len(detail) == 25
    assert PAPER_TABLE_2["rule"]["wltp_c3"][3] == 3.78  # C-MAX, as printed in the paper


def test_share_of_optimum_says_who_falls_behind():
    """RL's share of the DP optimum is a score only where both hold the trace alike."""
    frame = synthetic_table().set_index(["vehicle", "cycle", "strategy"]).sort_index()
    frame.loc[("prius", "us06", "dp"), "max_speed_miss_mps"] = 0.72    # DP prices a miss
    frame.loc[("volt", "us06", "rl_final"), "max_speed_miss_mps"] = 1.5  # RL falls behind
    rows = {tuple(c.strip() for c in line.split("|")[1:3]): line.split("|")[-2].strip()
            for line in table2_markdown(frame.reset_index()).splitlines() if line.count("|") > 10}

    def share(vehicle: str, cycle: str) -> str:
        kwh = frame.total_kwh
        return f"{100 * kwh[vehicle, cycle, 'dp'] / kwh[vehicle, cycle, 'rl_final']:.1f} %"

    assert rows[("Prius", "US06")] == share("prius", "us06") + " (DP 0.72 m/s behind)"
    assert rows[("Volt", "US06")] == "behind the trace"
    assert rows[("Volt", "UDDS")] == share("volt", "udds")
