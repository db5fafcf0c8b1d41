"""torch's thread count survives the loop's parallel drives (hev_rl/sim/__init__.py): numba's
OpenMP layer used to leave it at the core count after the first batched run."""

import os
import subprocess
import sys

PROBE = """
import torch
torch.set_num_threads(1)
torch.zeros(100_000).add_(1.0)  # torch's OpenMP state in use before the first drive
from hev_rl import simulate
simulate("prius", "udds")  # the rule's drive, through physics.run_batch's parallel loop
print(torch.get_num_threads())
"""


def test_a_drive_leaves_torch_on_its_one_thread():
    # Two numba threads whatever the machine, so that an OpenMP launch would have two to leave.
    env = {**os.environ, "NUMBA_NUM_THREADS": "2"}
    env.pop("NUMBA_THREADING_LAYER", None)
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         env=env, check=True, timeout=600)
    assert out.stdout.strip().splitlines()[-1] == "1"
