"""optim_probe on a hand-built checkpoint tree: each kernel's gradient RMS and relative change against numbers
computed by hand, and the refusal of a state without RMSProp's moments."""

import numpy as np
import pytest

from experiments import optim_probe


def _tree(w, mu, nu):
    params = {"q": {"params": {"Dense_0": {"kernel": w, "bias": np.zeros((1, 2))}}}}
    moments = lambda x: {"q": {"params": {"Dense_0": {"kernel": x, "bias": np.zeros((1, 2))}}}}
    # the shape orbax restores optax's chain in: a list whose inner state holds the moments
    return {"params": params, "opt_state": [{}, {"hyperparams": {}, "inner_state": [{"mu": moments(mu),
                                                                                     "nu": moments(nu)}]}]}


def test_gradient_rms_and_relative_change_match_the_hand_numbers():
    w = np.array([[[3.0, 4.0]]])  # one run, norm 5
    mu = np.array([[[0.1, 0.0]]])
    nu = np.array([[[0.02, 0.04]]])  # sqrt(0.02 - 0.01) = 0.1, sqrt(0.04) = 0.2: mean 0.15
    earlier = _tree(np.array([[[3.0, 3.5]]]), mu, nu)
    (row,) = optim_probe.summary(_tree(w, mu, nu), earlier)
    assert row["kernel"] == "q/params/Dense_0/kernel" and row["norm"] == pytest.approx(5.0)
    assert row["grad_rms"] == pytest.approx(0.15)
    assert row["rel_change"] == pytest.approx(0.5 / 5.0)
    assert "rel_change" not in optim_probe.summary(_tree(w, mu, nu))[0]  # no earlier checkpoint: no change


def test_a_state_without_rmsprop_moments_is_refused():
    tree = _tree(np.ones((1, 1, 2)), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)))
    tree["opt_state"] = [{}, {"inner_state": [{"count": np.int32(0)}]}]
    with pytest.raises(SystemExit, match="no centred RMSProp moments"):
        optim_probe.summary(tree)
