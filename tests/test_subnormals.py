"""Subnormals flushed to zero in the learner's update (hev_rl/agent/subnormals.py,
agent.flush_subnormals).

The mode's scope (on inside the block; outside, as it was, a caller's own choice kept), that it
acts in DDPG.update (an Adam moment of a weight that gets no gradient, planted subnormal, is 0
after a step with it and stays subnormal without), and that moments decaying into the
subnormals as training makes them leave every weight as IEEE arithmetic does (the option's
claim, measured on whole trainings in scripts/results/bench_subnormals.txt).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_learner import OBS_DIM, make_batch, tiny_cfg  # the learner tests' helpers

from hev_rl.agent.ddpg import DDPG
from hev_rl.agent.subnormals import flushed_subnormals, flushing


def _supported() -> bool:
    supported = torch.set_flush_denormal(True)
    torch.set_flush_denormal(False)
    return supported


pytestmark = pytest.mark.skipif(not _supported(), reason="this CPU cannot flush subnormals")

SUBNORMAL = 1e-40                    # below float32's least normal, 1.18e-38
STUCK = 3 * 2.0 ** -149              # three times the least subnormal: where 0.9 x rounds back


def product(x: float) -> float:
    """x (as a float32) times 1 in torch: 0 for a subnormal x where subnormals are flushed."""
    return float(torch.tensor([x], dtype=torch.float32) * 1.0)


def test_the_block_flushes_and_the_mode_is_as_it_was_after():
    assert not flushing() and product(SUBNORMAL) != 0.0
    with flushed_subnormals():
        assert flushing()
        assert product(SUBNORMAL) == 0.0
        assert product(1e-30) == pytest.approx(1e-30, rel=1e-6)  # normal floats untouched
    assert not flushing() and product(SUBNORMAL) != 0.0


def test_off_keeps_ieee_arithmetic():
    with flushed_subnormals(enabled=False):
        assert not flushing() and product(SUBNORMAL) != 0.0


def test_a_mode_the_caller_set_is_left_on():
    torch.set_flush_denormal(True)
    try:
        with flushed_subnormals():
            assert flushing()
        assert flushing()
    finally:
        torch.set_flush_denormal(False)


def test_the_mode_is_restored_when_the_block_raises():
    with pytest.raises(RuntimeError):
        with flushed_subnormals():
            raise RuntimeError("inside")
    assert not flushing()


def _agent_with_a_dead_unit(flush: bool, moment: float) -> DDPG:
    """A small agent whose critic's first hidden unit never fires (weights 0.01 into it, bias
    -100: its input never comes near 0), so that the weights into and out of it get exactly
    zero gradient while being of the size weights have, with those weights' first Adam moments
    planted at `moment` (and their second moments 0, as a weight never trained has them)."""
    torch.manual_seed(3)
    agent = DDPG(OBS_DIM, 1, tiny_cfg(f"agent.flush_subnormals={str(flush).lower()}",
                                      "agent.gamma=0.0"))
    first, second = agent.critic.layers[0], agent.critic.layers[1]
    with torch.no_grad():
        first.weight[0].fill_(0.01)
        first.bias[0] = -100.0
    opt = agent.critic_opt
    params = (first.weight, first.bias, second.weight)
    views = [m.view_as(p) for m, p in zip(opt._split(opt.exp_avg)[:3], params, strict=True)]
    # the unit's row of the first weights, its bias, its column of the second weights
    agent._dead_moments = [views[0][0], views[1][0:1], views[2][:, 0]]
    for dead in agent._dead_moments:
        dead.fill_(moment)
    return agent


def _dead_moments(agent: DDPG) -> np.ndarray:
    return np.concatenate([m.reshape(-1).numpy() for m in agent._dead_moments])


@pytest.mark.parametrize("explicit", [True, False])
def test_the_update_flushes_a_stuck_subnormal_moment_and_ieee_keeps_it(explicit):
    rng = np.random.default_rng(3)
    batch = make_batch(rng, 16)
    for flush in (True, False):
        agent = _agent_with_a_dead_unit(flush, STUCK)
        agent.explicit_gradients = explicit and agent.explicit_gradients
        assert np.all(_dead_moments(agent) == np.float32(STUCK))
        agent.update(batch)
        moments = _dead_moments(agent)
        if flush:
            assert np.all(moments == 0.0)
        else:  # 0.9 x 3 least subnormals rounds back to 3: without the flush it sticks
            assert np.all(moments == np.float32(STUCK))
        assert not flushing()  # the update leaves the thread's mode as it found it


def test_moments_decaying_through_the_subnormals_leave_the_weights_as_ieee_does():
    """The mechanism as training meets it: moments of the dead unit's weights start normal
    (1e-37) and shrink by beta1 per update, below float32's least normal after ~20 of the 60
    updates; IEEE keeps them as subnormals, the flush makes them 0. Every weight (the dead
    unit's included, 0.01 to 100 in size) ends equal to the bit. That holds on any CPU by design:
    both runs use the same kernels, and the flush changes only values below 1.2e-38, which move
    a weight by at most lr x 1.2e-38 / eps per update, below half the last bit of any weight
    above ~1e-26 (a weight that near 0 could take another last bit)."""
    rng = np.random.default_rng(4)
    batches = [make_batch(rng, 16) for _ in range(60)]
    agents = {}
    for flush in (True, False):
        agent = _agent_with_a_dead_unit(flush, 1e-37)
        torch.manual_seed(5)  # the same dropout masks for both
        for batch in batches:
            agent.update(batch)
        agents[flush] = agent
    ieee = _dead_moments(agents[False])
    assert np.all((ieee > 0) & (ieee < np.finfo(np.float32).tiny))  # decayed into subnormals
    assert np.all(_dead_moments(agents[True]) == 0.0)             # flushed
    for net in ("actor", "critic"):
        for p, q in zip(getattr(agents[True], net).parameters(),
                        getattr(agents[False], net).parameters(), strict=True):
            assert torch.equal(p, q), net
