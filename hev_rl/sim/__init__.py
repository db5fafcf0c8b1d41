"""The re-coded FASTSim loop: vehicles, cycles, the step's physics and drives over a cycle.

numba's threading layer is set here, before physics.run_batch's parallel loop first runs:
"workqueue", numba's own, unless NUMBA_THREADING_LAYER says otherwise. With the OpenMP layer
(numba's pick when torch has loaded its libgomp) a parallel launch leaves the calling thread's
OpenMP thread count at numba's (the core count), and torch reads the same count: after the
first evaluation, `train.torch_threads: 1` no longer held, and a tensor op over more than 32k
elements (Adam's step on twin critics) ran on a second, spinning thread (SAC's training at
1.7 x its wall time in CPU). run_batch's parallel loop is over independent runs, so the layer
does not change a result (tests/test_threads.py).
"""

import os

# Through the environment, not numba.config alone: numba's compiler re-reads its config from
# the environment (config.reload_config), which would put a value set only in numba.config
# back to "default"; and child processes inherit it.
os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

import numba  # noqa: E402  (after the variable, which numba reads on import)

numba.config.THREADING_LAYER = os.environ["NUMBA_THREADING_LAYER"]
