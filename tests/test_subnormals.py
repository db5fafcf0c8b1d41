"""Subnormals flushed to zero in the learner's update (hev_rl/agent/subnormals.py,
agent.flush_subnormals).

The mode's scope (on inside the block; outside, as it was, a caller's own choice kept), that it
acts in DDPG.update (an Adam moment of a weight that gets no gradient, planted subnormal, is 0
after a step with it and stays subnormal without), and that the weights come out of the same
updates equal to the bit either way, which is the option's claim: speed only.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hev_rl.agent.ddpg import DDPG
from hev_rl.agent.subnormals import flushed_subnormals, flushing
from test_learner import OBS_DIM, make_batch, tiny_cfg  # the learner tests' helpers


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


def _agent_with_a_dead_unit(flush: bool) -> tuple[DDPG, list[tuple[str, tuple]]]:
    """A small agent whose critic's first hidden unit never fires (zero weights, bias -1), so
    that its weights get exactly zero gradient, with those weights' first Adam moments planted
    at a subnormal (as they end after beta1 has shrunk them for long enough)."""
    torch.manual_seed(3)
    agent = DDPG(OBS_DIM, 1, tiny_cfg(f"agent.flush_subnormals={str(flush).lower()}",
                                      "agent.gamma=0.0"))
    first, second = agent.critic.layers[0], agent.critic.layers[1]
    with torch.no_grad():
        first.weight[0].zero_()
        first.bias[0] = -1.0
    opt = agent.critic_opt
    moments = dict(zip(("w0", "b0", "w1"), (m.view_as(p) for m, p in zip(
        opt._split(opt.exp_avg), (first.weight, first.bias, second.weight)))))
    dead = [("w0", (0, slice(None))), ("b0", (0,)), ("w1", (slice(None), 0))]
    for name, where in dead:
        moments[name][where] = STUCK
    agent._dead_moments = [moments[name][where] for name, where in dead]
    return agent, dead


def _dead_moments(agent: DDPG) -> np.ndarray:
    return np.concatenate([m.reshape(-1).numpy() for m in agent._dead_moments])


@pytest.mark.parametrize("explicit", [True, False])
def test_the_update_flushes_a_stuck_subnormal_moment_and_ieee_keeps_it(explicit):
    rng = np.random.default_rng(3)
    batch = make_batch(rng, 16)
    for flush in (True, False):
        agent, _ = _agent_with_a_dead_unit(flush)
        agent.explicit_gradients = explicit and agent.explicit_gradients
        assert np.all(_dead_moments(agent) == np.float32(STUCK))
        agent.update(batch)
        moments = _dead_moments(agent)
        if flush:
            assert np.all(moments == 0.0)
        else:  # 0.9 x 3 least subnormals rounds back to 3: without the flush it sticks
            assert np.all(moments == np.float32(STUCK))
        assert not flushing()  # the update leaves the thread's mode as it found it


def test_the_weights_are_the_same_to_the_bit_with_and_without_the_flush():
    rng = np.random.default_rng(4)
    batches = [make_batch(rng, 16) for _ in range(20)]
    agents = {}
    for flush in (True, False):
        agent, _ = _agent_with_a_dead_unit(flush)
        torch.manual_seed(5)  # the same dropout masks for both
        for batch in batches:
            agent.update(batch)
        agents[flush] = agent
    # the flush acted (the moments differ) ...
    assert not np.array_equal(_dead_moments(agents[True]), _dead_moments(agents[False]))
    # ... and no weight moved by it
    for net in ("actor", "critic"):
        for p, q in zip(getattr(agents[True], net).parameters(),
                        getattr(agents[False], net).parameters(), strict=True):
            assert torch.equal(p, q), net
