"""The track velocity filter (``perception.kalman``)."""

from __future__ import annotations

import numpy as np

from evade3d.perception.kalman import VelocityKF

Y = np.array([[0.0], [1.0], [0.0]])  # (3, 1): one observed direction


def _static_wall_filter() -> VelocityKF:
    """A wall's filter after five fits along its normal y: v = 0, σ_y ~ 0.01 m/s, x and z
    at the prior (3 m/s)."""
    kf = VelocityKF(prior_std=3.0, accel_std=0.05)
    for _ in range(5):
        kf.predict(1.0)
        assert kf.update(np.zeros(3), Y, np.array([4e-4]))
    return kf


def test_a_normal_slightly_off_the_observed_one_does_not_invent_tangential_motion():
    # measured (gap-16): a fit of the wall with its normal 0.01 rad towards x and a 0.16
    # m/s error along it moved v_x from 0 to -2.94 m/s (then -5.3): the 0.01 component of
    # the normal carried the error into the direction at the prior
    kf = _static_wall_filter()
    d = np.array([[-0.01], [1.0], [0.0]]) / np.hypot(0.01, 1.0)
    kf.predict(1.0)
    kf.update(0.16 * d[:, 0], d, np.array([6e-5]))
    assert abs(kf.v[0]) < 0.1
    assert np.sqrt(kf.P[0, 0]) > 2.0  # and x is still not known


def test_a_measurement_along_the_normal_still_updates_it():
    kf = _static_wall_filter()
    sd_before = kf.std_along(Y.T)[0]
    kf.predict(1.0)
    assert kf.update(np.array([0.0, 0.02, 0.0]), Y, np.array([4e-4]))
    assert 0.0 < kf.v[1] < 0.02
    assert kf.std_along(Y.T)[0] < sd_before + 0.05 * 1.0  # process noise of one second


def test_compiled_update_equals_numpy():
    # random fits along one to three directions, with outliers: three in a row restart
    rng = np.random.default_rng(4)
    truth = np.array([1.0, -2.0, 0.3])
    filters = [VelocityKF(3.0, 0.05, compiled=c) for c in (False, True)]
    outcomes = [[], []]
    for k in range(60):
        r = int(rng.integers(1, 4))
        d = np.linalg.qr(rng.normal(size=(3, 3)))[0][:, :r]
        var = rng.uniform(1e-4, 1e-2, r)
        z = truth + rng.normal(0.0, 0.005, 3) + (8.0 if k in (20, 21, 22, 40) else 0.0)
        for kf, out in zip(filters, outcomes, strict=True):
            kf.predict(1.0)
            out.append(kf.update(z, d, var))
    ref, got = filters
    assert outcomes[0] == outcomes[1] and ref.rejected == got.rejected >= 4
    assert not outcomes[0][20] and outcomes[0][22]  # the third outlier in a row restarts
    np.testing.assert_allclose(got.v, ref.v, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.P, ref.P, rtol=1e-9, atol=1e-15)
    assert np.allclose(ref.v, truth, atol=0.1)


def test_compiled_std_along_equals_numpy():
    # the filter's own covariances (C-ordered) and a Fortran-ordered one (numpy's then)
    rng = np.random.default_rng(5)
    kf, ref = VelocityKF(3.0, 0.05), VelocityKF(3.0, 0.05, compiled=False)
    for _ in range(10):
        kf.predict(1.0)
        d = np.linalg.qr(rng.normal(size=(3, 3)))[0][:, :2]
        kf.update(np.array([1.0, -2.0, 0.3]), d, np.array([1e-3, 1e-2]))
        ref.P = kf.P
        dirs = rng.normal(size=(200, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        for x in (dirs, dirs.T.copy().T, dirs[::2]):
            np.testing.assert_array_equal(kf.std_along(x), ref.std_along(x))
    kf.P = ref.P = np.asfortranarray(kf.P)
    np.testing.assert_array_equal(kf.std_along(dirs), ref.std_along(dirs))


def _face_filters() -> tuple[VelocityKF, VelocityKF]:
    """Two tracks' filters of one box face moving at (-2.5, 5, 0) m/s, its normal x: one
    has also seen the motion along the face (y, by its outline), the other has not."""
    both, normal_only = VelocityKF(3.0, 0.05), VelocityKF(3.0, 0.05)
    for _ in range(4):
        both.update(np.array([-2.5, 5.0, 0.0]), np.eye(3)[:, :2], np.array([1e-4, 1e-2]))
    normal_only.update(np.array([-2.5, 0.0, 0.0]), np.eye(3)[:, :1], np.array([1e-4]))
    return both, normal_only


def test_absorbing_a_duplicate_keeps_what_only_it_had_observed():
    both, survivor = _face_filters()
    assert survivor.std_along(np.eye(3))[1] > 2.9  # y at the prior
    assert survivor.absorb(both)
    assert abs(survivor.v[1] - 5.0) < 0.05 and survivor.std_along(np.eye(3))[1] < 0.2
    assert abs(survivor.v[0] + 2.5) < 0.01
    assert survivor.std_along(np.eye(3))[2] > 2.9  # z: neither observed it
    assert survivor.updates == 1 + 4


def test_an_inconsistent_duplicate_is_not_absorbed_and_starts_no_restart():
    _, survivor = _face_filters()
    wrong = VelocityKF(3.0, 0.05)
    wrong.update(np.array([-0.5, 1.0, 0.0]), np.eye(3)[:, :2], np.array([1e-4, 1e-3]))
    before = (survivor.v.copy(), survivor.P.copy(), survivor.updates)
    for _ in range(3):  # three in a row would restart a filter's fits
        assert not survivor.absorb(wrong)
    np.testing.assert_array_equal(survivor.v, before[0])
    np.testing.assert_array_equal(survivor.P, before[1])
    assert survivor.updates == before[2] and survivor.rejected == 0
    assert not survivor.absorb(VelocityKF(3.0, 0.05))  # nothing observed: nothing to take
