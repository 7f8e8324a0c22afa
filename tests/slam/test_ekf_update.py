"""The EKF plugin's covariance update (P - K H P, symmetrised) against filterpy's Joseph form."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("filterpy")


@pytest.mark.parametrize("n, m", [(3, 2), (23, 4), (203, 6)])
def test_update_equals_filterpys_joseph_form(n, m):
    from filterpy.kalman import ExtendedKalmanFilter

    from covplan_plugins.slam.ekf import _pose_ekf_class

    rng = np.random.default_rng(n)
    a = rng.normal(size=(n, n))
    P, x = a @ a.T + np.eye(n), rng.normal(size=(n, 1))
    H, R, z = rng.normal(size=(m, n)), np.eye(m) * 0.3, rng.normal(size=(m, 1))
    out = []
    for cls in (ExtendedKalmanFilter, _pose_ekf_class()):
        f = cls(n, m)
        f.x, f.P = x.copy(), P.copy()
        f.update(z, lambda s: H, lambda s: H @ s, R=R)
        out.append(f)
    ref, ours = out
    assert np.allclose(ours.x, ref.x, atol=1e-12)
    assert np.allclose(ours.P, ref.P, atol=1e-9 * np.abs(ref.P).max())
    assert np.array_equal(ours.P, ours.P.T)
    assert np.allclose(ours.K, ref.K) and np.allclose(ours.y, ref.y)
    assert not np.allclose(ours.P, P)  # the update did something
