"""The compiled detection kernel against the numpy reference path (physics/kernel.py)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stealth_onboard.physics import kernel
from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.physics.fusion import FusionRule, rank_k_bruteforce, rank_k_probability
from stealth_onboard.physics.radar import c2_for_r50
from stealth_onboard.physics.rcs import ConstantRcs, EllipsoidRcs, TableRcs

pytestmark = pytest.mark.skipif(not kernel.available(), reason="numba not importable")

ELLIPSOID = EllipsoidRcs(0.3172, 0.1784, 1.003)


def _table():
    aspect = np.linspace(0.0, 180.0, 19)
    roll = np.linspace(-45.0, 45.0, 7)
    a, r = np.meshgrid(aspect, roll, indexing="ij")
    rcs = 0.01 + 0.5 * np.sin(np.deg2rad(a)) ** 2 * (1 + 0.3 * np.cos(np.deg2rad(r)))
    return TableRcs(aspect, roll, rcs, source="test")


RCS_MODELS = {"ellipsoid": ELLIPSOID, "constant": ConstantRcs(0.5), "table": _table()}


def _net(n=13, rcs=ELLIPSOID, seed=0, c1=2.0, scans=3, fusion=None, span=25.0):
    rng = np.random.default_rng(seed)
    c1s = np.broadcast_to(np.asarray(c1, dtype=float), (n,))
    sites = tuple(RadarSite(f"R{i}", *rng.uniform(0, span, 2), 0.0, float(c1s[i]),
                            c2_for_r50(1.0, rng.uniform(8e3, 20e3))) for i in range(n))
    return NettedRadar(sites, rcs, scans=scans, fusion=fusion or FusionRule())


def _points(n=3000, seed=1, lo=-30.0, hi=55.0):
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(lo, hi, (n, 2)), rng.uniform(0.0, 3.0, n)]
    return pts, rng.uniform(-math.pi, math.pi, n), rng.uniform(-0.8, 0.8, n)


def _assert_rel(a, b, rel=1e-12):
    """Equal to ``rel`` relative (a floor of 1e-300 for values that underflow differently)."""
    a, b = np.asarray(a), np.asarray(b)
    bad = np.abs(a - b) > rel * np.maximum(np.abs(a), np.abs(b)) + 1e-300
    assert not bad.any(), (f"{bad.sum()} of {bad.size} differ; worst "
                           f"{a[bad][:3]} vs {b[bad][:3]}")


def _both(net, pts, course, roll, active=None):
    return (net.p_net(pts, course, roll, active, backend="numba"),
            net.p_net(pts, course, roll, active, backend="numpy"))


@pytest.mark.parametrize("model", sorted(RCS_MODELS))
def test_every_rcs_model_matches_numpy(model):
    net = _net(rcs=RCS_MODELS[model])
    pts, course, roll = _points()
    got, ref = _both(net, pts, course, roll)
    assert ref.min() < 1e-20 and ref.max() > 0.5  # far points and deep inside the net
    _assert_rel(got, ref)


@pytest.mark.parametrize("model", sorted(RCS_MODELS))
def test_inactive_radars_per_point_and_per_net(model):
    net = _net(rcs=RCS_MODELS[model])
    pts, course, roll = _points(2000)
    rng = np.random.default_rng(5)
    per_point = rng.random((len(pts), len(net))) < 0.6
    per_point[:50] = False  # points with no radar on: P_Net 0
    per_point[50:100] = True
    got, ref = _both(net, pts, course, roll, per_point)
    assert np.all(got[:50] == 0.0)
    _assert_rel(got, ref)
    one = rng.random(len(net)) < 0.5
    _assert_rel(*_both(net, pts, course, roll, one))
    # an inactive radar counts for nothing: the same as the net without it
    _assert_rel(net.p_net(pts, course, roll, one), net.subset(one).p_net(pts, course, roll))


def test_k0_step_from_four_to_five_radars():
    # ceil(1.5 sqrt 4) = 3, ceil(1.5 sqrt 5) = 4: switching the fifth radar on changes K0
    net = _net(5, span=10.0)
    pts, course, roll = _points(500, lo=0.0, hi=10.0)
    four = np.array([True, True, True, True, False])
    pd = net.detail(pts, course, roll).p_d
    p4 = net.p_net(pts, course, roll, four)
    p5 = net.p_net(pts, course, roll)
    _assert_rel(p4, rank_k_probability(pd[:, :4], 3))
    _assert_rel(p5, rank_k_probability(pd, 4))
    mixed = np.tile(four, (len(pts), 1))
    mixed[::2, 4] = True  # per point: every other point sees five radars
    got = net.p_net(pts, course, roll, mixed)
    _assert_rel(got[::2], p5[::2])
    _assert_rel(got[1::2], p4[1::2])


@pytest.mark.parametrize("fusion", [FusionRule(k0=1), FusionRule(k0=2), FusionRule(k0=13),
                                    FusionRule(k0=40), FusionRule(factor=1.0, rounding="round"),
                                    FusionRule(factor=2.0, rounding="floor")])
def test_fixed_and_auto_k0(fusion):
    net = _net(fusion=fusion)
    pts, course, roll = _points(1500)
    rng = np.random.default_rng(2)
    _assert_rel(*_both(net, pts, course, roll, rng.random((len(pts), len(net))) < 0.7))
    _assert_rel(*_both(net, pts, course, roll))


def test_empty_nets_and_no_points():
    empty = NettedRadar((), ELLIPSOID)
    pts, course, roll = _points(10)
    assert np.array_equal(empty.p_net(pts, course, roll, backend="numba"), np.zeros(10))
    net = _net(4)
    assert net.p_net(np.zeros((0, 3)), [], [], backend="numba").shape == (0,)
    off = net.p_net(pts, course, roll, np.zeros(4, bool), backend="numba")
    assert np.array_equal(off, np.zeros(10))
    st_ = kernel.Sites(np.zeros((0, 3)), [], [])
    assert np.array_equal(kernel.fuse(np.zeros((3, 0)), None, [0]), np.zeros(3))
    assert kernel.p_d_matrix(st_, kernel.ellipsoid(1, 1, 1), 3, pts, course, roll).shape == (
        10, 0)


@pytest.mark.parametrize("model", ["ellipsoid", "constant"])
def test_on_top_of_a_radar_and_very_far(model):
    net = _net(6, rcs=RCS_MODELS[model], c1=[2.0, 2.0, 1.5, 3.0, 2.7, 2.0])
    s = net.sites
    on_top = np.array([[s[0].x_km, s[0].y_km, 0.0],  # R = 0
                       [s[2].x_km, s[2].y_km, 0.0],  # R = 0, non-integer c1
                       [s[1].x_km, s[1].y_km, 1.5]])  # straight above: no horizontal bearing
    far = np.array([[1000.0, 1000.0, 2.0], [-3000.0, 20.0, 0.0], [40.0, 40.0, 3.0]])
    high = np.array([[s[1].x_km, s[1].y_km, 12.0]])  # straight above, P_D well below 1
    pts = np.vstack([on_top, far, high])
    course = np.array([0.3, -2.0, 1.0, 0.0, 2.0, -1.0, 0.5])
    roll = np.array([0.0, 0.7, -0.7, 0.2, 0.0, -0.4, 0.3])
    got, ref = _both(net, pts, course, roll)
    _assert_rel(got, ref)
    pd = kernel.p_d_matrix(net._ksites, net._krcs, net.scans, pts, course, roll)
    assert pd[0, 0] == 1.0 and pd[1, 2] == 1.0  # P_t = 1 at the radar
    assert 0.01 < pd[6, 1] < (0.99 if model == "ellipsoid" else 0.9999)
    # straight above, the aspect is nose-on (cos^2 = 1), as the numpy path takes it
    rcs = net.rcs(0.0, roll[6]) if model == "ellipsoid" else net.rcs.sigma_m2
    ref_pd = 1.0 - (1.0 - 1.0 / (1.0 + (s[1].c2 * 12e3**4 / rcs) ** s[1].c1)) ** net.scans
    assert pd[6, 1] == pytest.approx(ref_pd, rel=1e-9)
    assert 0.0 < got[4] < 1e-30  # 3000 km away: tiny, not rounded to 0
    assert np.all((got >= 0) & (got <= 1))


@pytest.mark.parametrize("scans", [1, 2, 3, 4, 5])
def test_scan_counts(scans):
    net = _net(scans=scans, c1=[2.0, 1.5, 3.0, 4.0, 2.0, 0.8, 2.0, 5.0, 2.0, 2.0, 1.0, 2.0, 2.0])
    pts, course, roll = _points(1500)
    got, ref = _both(net, pts, course, roll)
    _assert_rel(got, ref)
    pd = kernel.p_d_matrix(net._ksites, net._krcs, scans, pts, course, roll)
    _assert_rel(pd, net.detail(pts, course, roll).p_d)  # against the plain eq. 7-8 chain


@pytest.mark.parametrize("c1", [1.5, 2.5, 0.7, 3.0, 4.0, 7.0, 33.0])
def test_c1_integer_and_not(c1):
    # 3 and 4: products; 7: the general loop; 33: above MAX_INT_C1, the log form
    net = _net(c1=c1)
    pts, course, roll = _points(1500)
    _assert_rel(*_both(net, pts, course, roll))


def test_integer_c1_detection():
    n1 = kernel.integer_c1([2.0, 1.5, 1.0, 0.0, 32.0, 33.0, -2.0, 2.0000001])
    assert n1.tolist() == [2, -1, 1, -1, 32, -1, -1, -1]


def test_fuse_matches_rank_k_with_masks():
    rng = np.random.default_rng(3)
    p_d = rng.random((700, 9)) ** 3
    p_d[:100, 0] = 1.0
    p_d[100:200, 1] = 0.0
    act = rng.random((700, 9)) < 0.7
    k0s = kernel.k0_table(FusionRule(), 9)
    got = kernel.fuse(p_d, act, k0s)
    ref = rank_k_probability(np.where(act, p_d, 0.0), FusionRule().threshold(act.sum(axis=1)))
    _assert_rel(got, ref)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 7), seed=st.integers(0, 10_000), k0=st.sampled_from([None, 1, 2, 3]),
       scans=st.integers(1, 5))
def test_kernel_against_eq12_brute_force(n, seed, k0, scans):
    fusion = FusionRule(k0=k0)
    net = _net(n, seed=seed, scans=scans, fusion=fusion, span=15.0,
               c1=np.random.default_rng(seed).choice([2.0, 1.5, 3.0], n))
    pts, course, roll = _points(8, seed=seed, lo=-5.0, hi=20.0)
    act = np.random.default_rng(seed + 1).random((8, n)) < 0.75
    got = net.p_net(pts, course, roll, act, backend="numba")
    pd = net.detail(pts, course, roll).p_d
    for i in range(len(pts)):
        on = act[i]
        want = rank_k_bruteforce(pd[i, on], int(fusion.threshold(on.sum()))) if on.any() else 0
        assert got[i] == pytest.approx(want, rel=1e-10, abs=1e-300)


def test_backend_selection(monkeypatch):
    net = _net(3)
    pts, course, roll = _points(5)
    with pytest.raises(ValueError, match="backend"):
        net.p_net(pts, course, roll, backend="fortran")
    monkeypatch.setenv(kernel.ENV_VAR, "bogus")
    kernel.set_backend(None)
    with pytest.raises(ValueError, match=kernel.ENV_VAR):
        kernel.backend()
    monkeypatch.setenv(kernel.ENV_VAR, "numpy")
    kernel.set_backend(None)
    assert kernel.backend() == "numpy"
    monkeypatch.delenv(kernel.ENV_VAR)
    kernel.set_backend(None)
    assert kernel.backend() == "numba"


def test_warm_up_is_cheap_once_done():
    first = kernel.warm_up()
    assert isinstance(first, float) and first >= 0.0
    assert kernel.warm_up() == 0.0


@pytest.mark.parametrize("model", sorted(RCS_MODELS))
@pytest.mark.parametrize("margin", [0.05, 0.3, 1.0])
def test_pop_up_margin_matches_numpy_with_inactive_radars(model, margin):
    net = _net(rcs=RCS_MODELS[model])
    pts, course, roll = _points(1500)
    act = np.random.default_rng(5).random((len(pts), len(net))) < 0.8
    for active in (None, act, act[0]):
        got = net.p_net(pts, course, roll, active, backend="numba", margin=margin)
        ref = net.p_net(pts, course, roll, active, backend="numpy", margin=margin)
        _assert_rel(got, ref)
        plain = net.p_net(pts, course, roll, active, backend="numba")
        assert np.all(got >= plain) and np.any(got > plain + 1e-3)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 7), seed=st.integers(0, 10_000), k0=st.sampled_from([None, 1, 2, 3]),
       margin=st.floats(0.0, 1.0))
def test_pop_up_margin_is_eq12_with_one_more_radar(n, seed, k0, margin):
    """P_Net + a P(S = K0 - 1) is eq. 12 over the radars and one more of P_D a, K0 held
    (K0 = 1: no margin, a radar short of one is none)."""
    fusion = FusionRule(k0=k0)
    net = _net(n, seed=seed, fusion=fusion, span=15.0)
    pts, course, roll = _points(8, seed=seed, lo=-5.0, hi=20.0)
    got = net.p_net(pts, course, roll, backend="numba", margin=margin)
    ref = net.p_net(pts, course, roll, backend="numpy", margin=margin)
    pd = net.detail(pts, course, roll).p_d
    k = int(fusion.threshold(n))
    for i in range(len(pts)):
        want = (rank_k_bruteforce(np.r_[pd[i], margin], k) if k >= 2
                else rank_k_bruteforce(pd[i], k))
        assert got[i] == pytest.approx(want, rel=1e-10, abs=1e-15)
        assert ref[i] == pytest.approx(want, rel=1e-10, abs=1e-15)


def test_fuse_with_margin_matches_rank_k():
    rng = np.random.default_rng(4)
    p_d = rng.random((500, 9)) ** 2
    act = rng.random((500, 9)) < 0.7
    k0s = kernel.k0_table(FusionRule(), 9)
    got = kernel.fuse(p_d, act, k0s, margin=0.25)
    ref = rank_k_probability(np.where(act, p_d, 0.0), FusionRule().threshold(act.sum(axis=1)),
                             margin=0.25)
    _assert_rel(got, ref)
    assert np.any(got > kernel.fuse(p_d, act, k0s) + 1e-3)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_pop_up_margin_lifts_nothing_above_its_cap(backend):
    """Below the cap P_Net + a P(S = K0 - 1) up to the cap; at or above it eq. 12 itself, so
    the soft limit's band sees eq. 12's values."""
    net = _net()
    pts, course, roll = _points(3000)
    plain = net.p_net(pts, course, roll, backend=backend)
    full = net.p_net(pts, course, roll, backend=backend, margin=0.5)
    capped = net.p_net(pts, course, roll, backend=backend, margin=0.5, margin_cap=0.3)
    _assert_rel(capped, np.where(plain >= 0.3, plain, np.minimum(full, 0.3)))
    assert np.any((plain < 0.3) & (full > 0.3 + 1e-3)) and np.any(plain > 0.3)
