"""The evidence behind an answer and the verdict on it, against brute-force truths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapmatch.bench.integrity import reliability, row_of, summarise_integrity
from mapmatch.uncertainty import protection_radius
from mapmatch.uncertainty.integrity import Evidence, IntegrityModel, explained_share, forward_recall, significance


def _evidence(**kw):
    base = dict(score=0.95, margin=0.3, chance_z=5.0, log10_nfa=-3.0, explained=1.0, attitude_sigmas=0.2,
                points=500, tight=0.98, recall=0.9)
    return Evidence(**{**base, **kw})


def test_forward_recall_counts_the_predicted_pixels_that_are_seen():
    seen = np.zeros((10, 20), np.uint8)
    seen[:, :10] = 1  # the left half shows features
    uv = np.array([[2.2, 3.0], [8.6, 9.4], [12.0, 1.0], [19.4, 0.2], [25.0, 3.0], [np.nan, 1.0]] * 5)
    # 4 of every 6 are in the image (one beyond the right edge, one NaN); 2 of those 4 are seen
    assert forward_recall(uv, seen, min_points=20) == pytest.approx(0.5)
    assert math.isnan(forward_recall(uv, seen, min_points=21))  # too few in view to tell
    visible = np.ones((10, 20), bool)
    visible[:, 10:] = False  # a map feature behind a robot is not missed
    assert forward_recall(uv, seen, visible=visible, min_points=5) == 1.0


def test_explained_share_uses_a_tolerance_that_grows_with_range():
    d = np.array([0.04, 0.06, 0.10, np.inf])
    r = np.array([0.0, 1.0, 1.0, 1.0])
    assert explained_share(d, r, tolerance_m=0.05, slope=0.0) == 0.25
    assert explained_share(d, r, tolerance_m=0.05, slope=0.02) == 0.5  # 0.06 ≤ 0.05 + 0.02·1
    assert explained_share(np.zeros(0), np.zeros(0), tolerance_m=1, slope=0) == 0.0


def test_significance_of_a_fit_far_above_chance():
    chance = np.random.default_rng(0).normal(0.2, 0.05, 256)
    z, nfa = significance(0.7, chance, tests=1e4)
    assert z == pytest.approx(10.0, rel=0.15)
    assert nfa < -10  # 1e4 placements, a 10-σ fit: no false alarm
    z0, nfa0 = significance(0.2, chance, tests=1e4)
    assert abs(z0) < 0.3 and nfa0 == pytest.approx(math.log10(1e4) + math.log10(0.5), abs=0.1)


def test_the_verdict_finds_only_answers_that_fit_explain_and_recall():
    m = IntegrityModel(min_score=0.5, min_explained=0.6, min_recall=0.3)
    assert m.found(_evidence())
    assert not m.found(_evidence(score=0.4))
    assert not m.found(_evidence(explained=0.5))
    assert not m.found(_evidence(recall=0.2))
    assert m.found(_evidence(recall=math.nan))  # too little of the map in view to tell: not held against it
    assert m.confidence(_evidence(score=0.4)) == 0.0


def test_confidence_is_the_logistic_of_the_clipped_terms():
    m = IntegrityModel(bias=-10.0, w_score=5.0, w_margin=10.0, w_explained=2.0, w_tight=1.0, w_recall=3.0,
                       w_attitude=-0.5)
    e = _evidence(margin=math.inf, attitude_sigmas=9.0)  # no rival: the margin's cap; attitude capped at 6
    lack = lambda v: -math.log(max(1.0 - v, 1e-3))  # noqa: E731  (a share of 1 is capped at 10⁻³)
    t = -10 + 5 * lack(0.95) + 10 * 0.3 + 2 * lack(1.0) + 1 * lack(0.98) + 3 * 0.9 - 0.5 * 6.0
    assert m.confidence(e) == pytest.approx(1 / (1 + math.exp(-t)))
    assert m.confidence(_evidence(margin=5.0)) == m.confidence(_evidence(margin=0.3))  # no buying trust
    assert m.confidence(_evidence(margin=0.0)) < m.confidence(_evidence(margin=0.2))


def test_the_root_margin_and_the_attitude_pieces_enter_as_written():
    m = IntegrityModel(bias=-2.0, w_sqrt_margin=4.0, w_attitude=0.5, attitude_knee=1.0, w_attitude_excess=2.0,
                       w_unpolished=-3.0, w_score=0.0, w_margin=0.0, w_explained=0.0)
    logistic = lambda t: 1 / (1 + math.exp(-t))  # noqa: E731
    # 0.09 of margin enters as 0.3; 2.5 σ of correction as 0.5·2.5 + 2·1.5
    assert m.confidence(_evidence(margin=0.09, attitude_sigmas=2.5)) == pytest.approx(
        logistic(-2.0 + 4.0 * 0.3 + 0.5 * 2.5 + 2.0 * 1.5))
    # an answer the polish did not move: the unpolished weight and no attitude term
    assert m.confidence(_evidence(margin=0.09, attitude_sigmas=0.0)) == pytest.approx(logistic(-2.0 + 1.2 - 3.0))
    # the excess is capped at 5 σ past the knee, the root margin at √0.3
    assert m.confidence(_evidence(margin=9.0, attitude_sigmas=60.0)) == pytest.approx(
        logistic(-2.0 + 4.0 * math.sqrt(0.3) + 0.5 * 6.0 + 2.0 * 5.0))
    assert m.terms(_evidence()).shape == (9,)


def test_fit_integrity_recovers_a_known_logistic_on_the_weights_it_is_given():
    from mapmatch.bench.fit import fit_integrity

    gen = np.random.default_rng(4)
    truth = IntegrityModel(bias=-3.0, w_score=0.0, w_margin=0.0, w_explained=0.0, w_sqrt_margin=6.0,
                           w_unpolished=-1.5)
    rows = []
    for _ in range(6000):
        e = _evidence(margin=float(gen.uniform(0, 0.3)), attitude_sigmas=float(gen.choice([0.0, 0.3])))
        right = bool(gen.random() < truth.confidence(e))
        rows.append({"group": "ordinary", "found": True, "right": right,
                     **{f"ev_{k}": v for k, v in e.to_dict().items()}})
    got = fit_integrity(rows, IntegrityModel(), l2=1e-6, weights=("w_sqrt_margin", "w_unpolished"))
    assert got.bias == pytest.approx(-3.0, abs=0.35)
    assert got.w_sqrt_margin == pytest.approx(6.0, abs=0.8)
    assert got.w_unpolished == pytest.approx(-1.5, abs=0.3)
    assert got.w_score == got.w_margin == got.w_attitude == 0.0  # the weights not fitted are 0
    with pytest.raises(ValueError, match="weights must be some of"):
        fit_integrity(rows, IntegrityModel(), weights=("w_nonsense",))


def test_protection_radius_is_k_sigma_of_the_larger_axis_or_the_map():
    cov = np.diag([0.04 ** 2, 0.01 ** 2, 1.0])
    assert protection_radius(cov, confident=True, k=3.5, unbounded_m=12.0) == pytest.approx(0.14)
    assert protection_radius(cov, confident=False, k=3.5, unbounded_m=12.0) == 12.0
    assert protection_radius(np.full((3, 3), np.nan), confident=True, k=3.5, unbounded_m=12.0) == 12.0
    # a systematic share (a focal length's) is bounded at 3.72 σ, the rest at k σ
    share = np.diag([0.03 ** 2, 0.02 ** 2, 0.0])
    r = protection_radius(cov + share, confident=True, k=12.0, unbounded_m=12.0, systematic=share)
    assert r == pytest.approx(12.0 * 0.04 + 3.72 * 0.03)
    assert r < protection_radius(cov + share, confident=True, k=12.0, unbounded_m=12.0)
    assert protection_radius(cov + share, confident=True, k=12.0, unbounded_m=0.3, systematic=share) == 0.3


class _Result:
    def __init__(self, x, y, h, confident, found=True, cov=0.01):
        self.x, self.y, self.heading_deg, self.confident, self.found = x, y, h, confident, found
        self.confidence = 0.9 if confident else 0.1
        self.covariance = np.diag([cov ** 2, cov ** 2, 1.0])
        self.protection_radius_m = 3.5 * cov if confident else 50.0
        self.evidence = None


def test_the_integrity_summary_counts_confident_and_wrong_per_group():
    truth = (0.0, 0.0, 0.0)
    rows = [row_of("ordinary", truth, _Result(0.01, 0.0, 1.0, True), success_m=0.3, success_deg=15)
            for _ in range(9)]
    rows.append(row_of("ordinary", truth, _Result(2.0, 0.0, 1.0, False), success_m=0.3, success_deg=15))
    rows += [row_of("off_map", None, _Result(1.0, 1.0, 0.0, True), success_m=0.3, success_deg=15),
             row_of("off_map", None, _Result(1.0, 1.0, 0.0, False), success_m=0.3, success_deg=15),
             row_of("off_map", None, None, success_m=0.3, success_deg=15, error="NoFeaturesError")]
    s = summarise_integrity(rows, ordinary=("ordinary",))
    o, f = s["groups"]["ordinary"], s["groups"]["off_map"]
    assert (o["right"], o["confident"], o["confident_wrong"], o["right_confident_share"]) == (9, 9, 0, 1.0)
    assert (f["answers"], f["not_found"], f["confident_wrong"], f["confident_wrong_share"]) == (2, 1, 1, 1.0)
    assert s["pooled_failure"]["confident_wrong"] == 1
    assert f["protection_holds"] == 0.0  # a confident answer of a place that is not there bounds nothing
    met = {t["target"]: t["met"] for t in s["targets"]}
    assert met["right answers confident, ordinary groups"] and not met["confident and wrong, worst failure group"]


def test_reliability_bins_hold_the_share_right():
    c = np.array([0.05, 0.05, 0.95, 0.95, 0.95, 0.95])
    r = np.array([False, False, True, True, True, False])
    rel = reliability(c, r, bins=10)
    assert [(b["answers"], b["right"]) for b in rel] == [(2, 0.0), (4, 0.75)]


def test_within_probability_is_the_circular_gaussian_bound():
    from mapmatch.uncertainty import within_probability

    # isotropic: exactly the Rayleigh distribution's CDF
    assert within_probability(np.diag([0.01, 0.01, 4.0]), 0.1) == pytest.approx(1 - math.exp(-0.5))
    assert within_probability(np.diag([0.01, 0.01]), 0.3) == pytest.approx(1 - math.exp(-4.5))
    # an ellipse: a lower bound on the Monte-Carlo share, and the larger axis decides
    cov = np.array([[0.04, 0.015], [0.015, 0.01]])
    gen = np.random.default_rng(0)
    e = gen.multivariate_normal([0, 0], cov, 200_000)
    share = float(np.mean(np.hypot(e[:, 0], e[:, 1]) <= 0.25))
    bound = within_probability(cov, 0.25)
    lam = np.linalg.eigvalsh(cov)
    assert bound == pytest.approx(1 - math.exp(-0.25 ** 2 / (2 * lam.max())))
    assert bound <= share <= 1 - math.exp(-0.25 ** 2 / (2 * lam.min()))  # between the two circles
    assert within_probability(None, 1.0) == 0.0
    assert within_probability(np.full((2, 2), np.nan), 1.0) == 0.0
    assert within_probability(np.diag([25.0, 1e-6]), 0.3) < 0.01  # metres along a line: nowhere near


def _quadratic(A: np.ndarray, centre: np.ndarray):
    """A concave quadratic score over the first len(A) pose columns, peak at ``centre``."""
    def f(X: np.ndarray) -> np.ndarray:
        d = X[:, : len(A)] - centre[: len(A)]
        return -0.5 * np.einsum("ni,ij,nj->n", d, A, d)
    return f


def test_peak_covariance_marginalises_a_nuisance_column_in_closed_form():
    from mapmatch.uncertainty import peak_covariance
    # x and tilt trade: the score along x is steep at a fixed tilt, shallow once tilt may follow
    A = np.array([[4.0, 0.0, 0.0, 3.0], [0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0], [3.0, 0.0, 0.0, 2.5]])
    pose = np.array([1.0, -2.0, 30.0, 0.4, 0.0, 1.0])
    f, n, kappa, sigma = _quadratic(A, pose), 50, 0.8, 1.5
    held = peak_covariance(f, pose, n_points=n, kappa=kappa, floor=(0.0, 0.0, 0.0))
    np.testing.assert_allclose(held, np.linalg.inv(A[:3, :3]) * kappa / n, rtol=1e-6)
    free = peak_covariance(f, pose, n_points=n, kappa=kappa, floor=(0.0, 0.0, 0.0), nuisance=[(3, 0.1, sigma)])
    info = A * n / kappa
    info[3, 3] += 1.0 / sigma**2
    np.testing.assert_allclose(free, np.linalg.inv(info)[:3, :3], rtol=1e-6)
    # x keeps a tenth of its information (3² of 4 · 2.5) plus the prior's: its variance
    # grows 9.75-fold; y and the heading keep theirs
    assert free[0, 0] / held[0, 0] == pytest.approx(9.751, rel=1e-3)
    np.testing.assert_allclose(np.diag(free)[1:], np.diag(held)[1:], rtol=1e-9)


def test_a_camera_known_to_its_prior_alone_carries_its_whole_sigma_into_the_pose():
    """With ``camera_from_view`` False the view's sharp curvature in tilt does not narrow
    the tilt's prior: the peak's x at a tilt off by c moves by J c = −A_xt / A_xx · c = −¾ c,
    so x's variance is the held one plus (¾ σ)², however many points pin the tilt."""
    from mapmatch.uncertainty import peak_covariance
    A = np.array([[4.0, 0.0, 0.0, 3.0], [0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0], [3.0, 0.0, 0.0, 2.5]])
    pose = np.array([1.0, -2.0, 30.0, 0.4, 0.0, 1.0])
    f, kappa, sigma = _quadratic(A, pose), 0.8, 1.5
    for n in (50, 50_000):
        held = peak_covariance(f, pose, n_points=n, kappa=kappa, floor=(0.0, 0.0, 0.0))
        prior = peak_covariance(f, pose, n_points=n, kappa=kappa, floor=(0.0, 0.0, 0.0), nuisance=[(3, 0.1, sigma)],
                                camera_from_view=False)
        view = peak_covariance(f, pose, n_points=n, kappa=kappa, floor=(0.0, 0.0, 0.0), nuisance=[(3, 0.1, sigma)])
        # the argmax of f over x with the tilt pinned c away from the peak: an independent check of J
        c = 0.2
        xs = np.linspace(-1.0, 3.0, 40_001)
        X = np.tile(pose, (len(xs), 1))
        X[:, 0], X[:, 3] = xs, pose[3] + c
        J = (xs[np.argmax(f(X))] - pose[0]) / c
        assert J == pytest.approx(-0.75, abs=1e-3)
        assert prior[0, 0] == pytest.approx(held[0, 0] + (J * sigma) ** 2, rel=1e-3)
        np.testing.assert_allclose(np.diag(prior)[1:], np.diag(held)[1:], rtol=1e-9)
        # the view's own information narrows the prior only when it is let to
        assert view[0, 0] < prior[0, 0]
    assert view[0, 0] < 0.01 * prior[0, 0]  # 50 000 points: the fitted tilt pins x; the prior does not


def test_peak_covariance_refuses_a_nuisance_column_of_the_pose_itself():
    from mapmatch.errors import MapmatchError
    from mapmatch.uncertainty import peak_covariance
    f = _quadratic(np.eye(3), np.zeros(3))
    with pytest.raises(MapmatchError, match="nuisance columns"):
        peak_covariance(f, np.zeros(6), n_points=10, nuisance=[(2, 0.1, 1.0)])


def test_fit_held_scale_recovers_a_covariance_that_grows_with_the_camera_correction():
    from mapmatch.bench.fit import fit_held_scale
    from mapmatch.uncertainty import Calibration

    gen = np.random.default_rng(4)

    def run(n, lo, hi):
        # the truth's spread: 0.5 × (1 + 2 min(a, 1)) times the reported covariance (I cm²)
        a = gen.uniform(lo, hi, n)
        s = np.sqrt(0.5 * (1.0 + 2.0 * np.minimum(a, 1.0)))
        d = gen.normal(0.0, 1.0, (n, 2)) * s[:, None] * 0.01
        return [{"group": "ordinary", "right": True, "confident": True, "cov_xy": [[1e-4, 0.0], [0.0, 1e-4]],
                 "dx": float(x), "dy": float(y), "ev_attitude_sigmas": float(c)} for (x, y), c in zip(d, a)]

    # a camera as told (hardly corrected) to a jittered one (corrected by 1-2 σ)
    sets = [run(3000, 0.0, 0.2), run(3000, 0.2, 0.6), run(3000, 0.6, 1.0), run(3000, 1.0, 2.0)]
    fit = fit_held_scale(sets, used=Calibration())
    assert fit["held_scale"] == pytest.approx(0.5, rel=0.15)
    assert fit["held_gain"] / fit["held_scale"] == pytest.approx(2.0, abs=0.5)
    assert all(abs(s - 0.68) < 0.03 for s in fit["shares"])
    # the rows' own held factor is divided out: rows made with it fit to the same numbers
    used = Calibration(held_scale=2.0, held_gain=1.0, held_cap_sigmas=0.5)
    scaled = [[{**r, "cov_xy": (np.asarray(r["cov_xy"]) * used.held_factor(r["ev_attitude_sigmas"])).tolist()}
               for r in rows] for rows in sets]
    again = fit_held_scale(scaled, used=used)
    assert again["held_scale"] == pytest.approx(fit["held_scale"]) and again["held_gain"] == pytest.approx(fit["held_gain"])
    with pytest.raises(ValueError, match="need 20"):
        fit_held_scale([sets[0][:10]], used=Calibration())
