"""Stepping a batched env beside gymnasium's reference envs, shared by the env tests."""

import numpy as np


def run_against_reference(ours, refs, steps, rng, atol=None):
    """Step ``ours`` and the reference envs with the same random actions and compare every
    output; NEXT_STEP autoreset is emulated on the reference side by ``reset()`` (which
    continues the reference's generator). Observations must be equal, or within ``atol``.

    :returns: counts of terminations, truncations and autoreset steps seen.
    """
    n = ours.num_envs
    n_actions = int(ours.single_action_space.n)
    prev_done = np.zeros(n, dtype=bool)
    counts = {"terminated": 0, "truncated": 0, "autoreset": 0}
    for _ in range(steps):
        actions = rng.integers(0, n_actions, n)
        obs, reward, term, trunc, info = ours.step(actions)
        assert info == {} and obs.dtype == np.float32
        r_obs = np.empty_like(obs)
        r_rew, r_term, r_trunc = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)
        for i, ref in enumerate(refs):
            if prev_done[i]:
                r_obs[i] = ref.reset()[0]
            else:
                r_obs[i], r_rew[i], r_term[i], r_trunc[i], _ = ref.step(int(actions[i]))
        if atol is None:
            assert np.array_equal(obs, r_obs)
        else:
            np.testing.assert_allclose(obs, r_obs, rtol=0, atol=atol)
        assert np.array_equal(reward, r_rew)
        assert np.array_equal(term, r_term) and np.array_equal(trunc, r_trunc)
        counts["autoreset"] += int(prev_done.sum())
        prev_done = term | trunc
        counts["terminated"] += int(term.sum())
        counts["truncated"] += int(trunc.sum())
    return counts
