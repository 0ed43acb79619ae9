"""The covariance recursion written once (filters/recursion.py) and the one normalisation of an
innovation, against their textbook forms."""

import numpy as np

from adaptnav.filters.kalman import Innovation, in_sigmas, normalized
from adaptnav.filters.recursion import carried_states, joseph, predicted, update_map, without_state


def _spd(n, seed):
    a = np.random.default_rng(seed).normal(size=(n, n))
    return a @ a.T + n * np.eye(n)


def test_prediction_and_joseph_update_are_the_textbook_forms():
    P, Q = _spd(3, 1), _spd(3, 2)
    Phi = np.random.default_rng(3).normal(size=(3, 3))
    np.testing.assert_allclose(predicted(P, Phi, Phi.T, Q), Phi @ P @ Phi.T + Q)
    sym = predicted(P, Phi, Phi.T, Q, symmetrize=True)
    assert np.array_equal(sym, sym.T)
    h, r = np.array([1.0, 0.0, 0.5]), 2.0
    K = P @ h / (h @ P @ h + r)
    A = update_map(K, h, np.eye(3))
    np.testing.assert_allclose(A, np.eye(3) - np.outer(K, h))
    np.testing.assert_allclose(joseph(P, A, r, np.outer(K, K)), A @ P @ A.T + r * np.outer(K, K))
    # at the optimal gain the Joseph form is P - K S K'
    S = h @ P @ h + r
    np.testing.assert_allclose(joseph(P, A, r, np.outer(K, K)), P - S * np.outer(K, K), rtol=1e-12)


def test_a_restarted_state_and_a_model_change():
    P = _spd(3, 4)
    Z = without_state(P, 1)
    assert not Z[1].any() and not Z[:, 1].any() and Z[0, 0] == P[0, 0] and P[1, 1] != 0.0
    stack = without_state(np.stack([P, P]), 2)
    assert not stack[:, 2].any() and not stack[:, :, 2].any()
    new_ix, old_ix = carried_states(("s", "v", "b1"), ("s", "b2", "v"))
    assert new_ix.tolist() == [0, 2] and old_ix.tolist() == [0, 1]


def test_an_innovation_is_normalised_one_way():
    inn = Innovation(np.array([3.0, -4.0]), 4.0, np.zeros(2), np.zeros(2), 1.0, False, -4.0)
    assert in_sigmas(inn.innovation, inn.variance) == [1.5, -2.0]
    assert normalized([inn, inn]) == [[1.5, -2.0], [1.5, -2.0]]
    assert inn.normalized == -2.0
    assert normalized([inn, inn._replace(diffuse=True)]) is None
    assert normalized([inn._replace(variance=0.0)]) is None
