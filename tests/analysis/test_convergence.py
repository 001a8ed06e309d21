"""Convergence studies: least-squares rates, level clouds, reproducibility, and the rates of theory
§9.

Rate bands: the uniform lattice must give alpha_p >= 1.9 (issue 5); distorted clouds are asserted at
0.9 x the figure theory §9 reports for eta = 2 with Shepard volumes (levels 20-160 there, 20-80
here, where the pre-asymptotic rates are higher), with an upper bound 2.3 that catches a broken
error measure; on the high distribution the Lukyanov-Vuik flux, with the clouds' Voronoi volumes
(the studies' default), also meets the goal alpha_u >= 1.75 (GOAL_HIGH). The flux uses the default
quadratic reconstruction.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import anisph
from anisph.analysis.convergence import (
    GOAL_HIGH,
    TALK_TABLE,
    check_levels,
    convergence_studies,
    convergence_study,
    fit_rate,
    level_cloud,
    successive_rates,
    talk_table,
)
from anisph.cases import get_case

LEVELS = (20, 40, 80)
SEED_D = get_case("seed", tensor="D")
SEED_N = get_case("seed", tensor="N")
UPPER = 2.3


def by_key(results):
    return {(r.tensor, r.scheme): r for r in results}


@pytest.fixture(scope="module")
def uniform():
    """The talk's schemes as specified: the corrected SPH gradient in the correction terms."""
    return by_key(
        convergence_studies(
            [SEED_D, SEED_N], ["lukyanov-vuik", "full-moment"], "uniform", LEVELS, gradient="sph"
        )
    )


@pytest.fixture(scope="module")
def uniform_quadratic():
    return by_key(
        convergence_studies(
            [SEED_D, SEED_N],
            ["lukyanov-vuik", "full-moment"],
            "uniform",
            LEVELS,
            gradient="quadratic",
        )
    )


@pytest.fixture(scope="module")
def weak():
    return by_key(convergence_studies([SEED_D, SEED_N], ["lukyanov-vuik"], "weak", LEVELS, seed=0))


@pytest.fixture(scope="module")
def high():
    return by_key(
        convergence_studies(
            [SEED_D, SEED_N], ["lukyanov-vuik", "full-moment"], "high", LEVELS, seed=0
        )
    )


@pytest.fixture(scope="module")
def smooth():
    return by_key(convergence_studies([SEED_N], ["lukyanov-vuik", "full-moment"], "smooth", LEVELS))


# ---- fits -------------------------------------------------------------------------------------


def test_fit_rate_recovers_a_power_law():
    h = np.array([0.1, 0.05, 0.025, 0.0125])
    C, alpha = fit_rate(h, 0.7 * h**1.5)
    assert alpha == pytest.approx(1.5, abs=1e-12)
    assert C == pytest.approx(0.7, rel=1e-12)


def test_fit_rate_is_least_squares_over_all_levels():
    h = np.array([0.1, 0.05, 0.025])
    e = np.array([1e-2, 2e-3, 6e-4])
    # normal equations of log e = log C + alpha log h, solved by hand
    x, y = np.log(h), np.log(e)
    alpha = ((x - x.mean()) * (y - y.mean())).sum() / ((x - x.mean()) ** 2).sum()
    C = math.exp(y.mean() - alpha * x.mean())
    assert fit_rate(h, e) == pytest.approx((C, alpha), rel=1e-12)


def test_successive_rates():
    assert successive_rates([0.1, 0.05, 0.025], [4e-2, 1e-2, 5e-3]) == pytest.approx([2.0, 1.0])


@pytest.mark.parametrize(
    ("h", "e", "match"),
    [
        ([0.1], [1e-2], ">= 2"),
        ([0.1, 0.05], [1e-2, 0.0], "positive"),
        ([0.1, 0.1], [1e-2, 1e-3], "distinct"),
        ([0.1, 0.05], [1e-2], "equal-length"),
    ],
)
def test_fit_rate_rejects_bad_input(h, e, match):
    with pytest.raises(ValueError, match=match):
        fit_rate(h, e)


@pytest.mark.parametrize(
    ("levels", "match"),
    [
        ([20], "at least 2"),
        ([20, 20], "distinct"),
        ([20, 1], ">= 2"),
        ([20, 40.0], "integers"),
        ([20, True], "integers"),
    ],
)
def test_check_levels_rejects_bad_levels(levels, match):
    with pytest.raises(ValueError, match=match):
        check_levels(levels)


def test_check_levels_sorts():
    assert check_levels([80, 20, 40]) == [20, 40, 80]


# ---- clouds -----------------------------------------------------------------------------------


def test_level_n_is_a_lattice_of_n_plus_one_points_per_axis():
    cloud = level_cloud(SEED_N, 20, "uniform")
    assert cloud.n == 21 * 21
    assert cloud.spacing == pytest.approx(1 / 20)
    assert cloud.volumes.sum() == pytest.approx(1.0)
    assert len(np.unique(cloud.points[:, 0])) == 21


@pytest.mark.parametrize(("distribution", "amplitude"), [("weak", 0.1), ("high", 0.3)])
def test_jittered_levels_move_interior_particles_within_the_amplitude(distribution, amplitude):
    base = level_cloud(SEED_N, 20, "uniform")
    cloud = level_cloud(SEED_N, 20, distribution, seed=3)
    shift = np.abs(cloud.points - base.points) / base.spacing
    assert shift[cloud.boundary].max() == 0.0
    assert amplitude * 0.9 < shift[cloud.interior].max() <= amplitude
    # The cells of the moved particles in the case's box: they tile it.
    assert cloud.volume_method == "voronoi"
    assert cloud.volumes.sum() == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(cloud.volumes, anisph.core.cloud.voronoi_volumes(cloud.points))


def test_shepard_volumes_follow_the_study_eta_and_kernel():
    cloud = level_cloud(SEED_N, 12, "high", eta=1.5, kernel="wendland", volumes="shepard")
    assert cloud.volume_method == "shepard(eta=1.5, wendland)"
    expected = anisph.shepard_volumes(cloud.points, 1.5 * cloud.spacing, "wendland")
    np.testing.assert_allclose(cloud.volumes, expected)


def test_voronoi_volumes_of_a_level_ignore_the_study_eta_and_kernel():
    a = level_cloud(SEED_N, 12, "high", seed=1)
    b = level_cloud(SEED_N, 12, "high", seed=1, eta=1.5, kernel="wendland")
    np.testing.assert_array_equal(a.volumes, b.volumes)
    assert level_cloud(SEED_N, 12, "uniform", volumes="shepard").volume_method == "given"


def test_unknown_volumes_are_refused_before_any_work():
    with pytest.raises(
        ValueError, match="volumes 'cells' is unknown; known volumes: voronoi, shepard"
    ):
        level_cloud(SEED_N, 10, "high", volumes="cells")
    with pytest.raises(ValueError, match="volumes 'cells'"):
        convergence_study(SEED_N, distribution="high", levels=(10, 20), volumes="cells")


def test_smooth_level_keeps_the_boundary_and_moves_the_interior():
    base = level_cloud(SEED_N, 20, "uniform")
    cloud = level_cloud(SEED_N, 20, "smooth")
    np.testing.assert_array_equal(cloud.points[cloud.boundary], base.points[base.boundary])
    assert np.abs(cloud.points - base.points).max() > 0.5 * 0.06


def test_unknown_distribution_lists_the_known_ones():
    with pytest.raises(ValueError, match="unknown.*uniform, weak, high, smooth"):
        level_cloud(SEED_N, 10, "lumpy")
    with pytest.raises(ValueError, match="distribution 'lumpy'"):
        convergence_study(SEED_N, distribution="lumpy", levels=(10, 20))


def test_unknown_scheme_and_case_are_refused_before_any_work():
    with pytest.raises(ValueError, match="scheme 'nope' is unknown"):
        convergence_study(SEED_N, scheme="nope", levels=(10, 20))
    with pytest.raises(ValueError, match="case 'nope' is unknown"):
        convergence_study("nope", levels=(10, 20))


def test_cases_of_different_dimension_cannot_share_clouds():
    with pytest.raises(ValueError, match="share dimension"):
        convergence_studies([SEED_N, get_case("seed-3d")], ["lukyanov-vuik"], "uniform", (4, 6))


# ---- results ----------------------------------------------------------------------------------


def test_same_seed_reproduces_bit_for_bit_and_another_seed_differs():
    a = convergence_study(SEED_N, distribution="high", levels=(10, 20), seed=7)
    b = convergence_study(SEED_N, distribution="high", levels=(10, 20), seed=7)
    c = convergence_study(SEED_N, distribution="high", levels=(10, 20), seed=8)
    assert [(r.e_p, r.e_u, r.e_p_max, r.e_u_max) for r in a.errors] == [
        (r.e_p, r.e_u, r.e_p_max, r.e_u_max) for r in b.errors
    ]
    assert a.rates == b.rates
    assert a.errors[1].e_p != c.errors[1].e_p


def test_one_geometry_per_level_serves_every_case_and_scheme(monkeypatch):
    built = []
    real = anisph.Discretisation.geometry

    def counting(self, cloud):
        built.append(cloud)
        return real(self, cloud)

    monkeypatch.setattr(anisph.Discretisation, "geometry", counting)
    results = convergence_studies(
        [SEED_D, SEED_N], ["lukyanov-vuik", "full-moment"], "weak", (8, 12), eta=2.0
    )
    assert len(built) == 2
    # Each scheme at its own eta (lukyanov-vuik 2, full-moment 1.3): one Geometry per eta.
    built.clear()
    own = convergence_studies([SEED_D, SEED_N], ["lukyanov-vuik", "full-moment"], "weak", (8, 12))
    assert len(built) == 4
    assert [r.eta for r in own] == [2.0, 1.3, 2.0, 1.3]
    assert [(r.tensor, r.scheme) for r in results] == [
        ("D", "lukyanov-vuik"),
        ("D", "full-moment"),
        ("N", "lukyanov-vuik"),
        ("N", "full-moment"),
    ]


def test_result_dict_has_the_api_keys_and_consistent_fits():
    res = convergence_study(
        "seed", scheme="full-moment", levels=(10, 20, 40), distribution="uniform"
    )
    d = res.to_dict()
    for key in ("case", "tensor", "distribution", "scheme", "levels", "errors", "rates", "C"):
        assert key in d
    assert d["case"] == "seed" and d["tensor"] == "N" and d["levels"] == [10, 20, 40]
    assert [set(("n", "h", "e_p", "e_u")) <= set(e) for e in d["errors"]] == [True] * 3
    assert [e["n"] for e in d["errors"]] == [10, 20, 40]
    assert [e["h"] for e in d["errors"]] == pytest.approx([0.1, 0.05, 0.025])
    assert [e["N"] for e in d["errors"]] == [121, 441, 1681]
    for key in ("p", "u"):
        h = [e["h"] for e in d["errors"]]
        errs = [e[f"e_{key}"] for e in d["errors"]]
        assert (d["C"][key], d["rates"][key]) == pytest.approx(fit_rate(h, errs))
        # support radius 2 eta dx (full-moment's own eta 1.3): C_support = C (2 eta)^(-alpha)
        assert d["eta"] == 1.3
        assert d["C_support"][key] == pytest.approx(
            d["C"][key] * 2.6 ** (-d["rates"][key]), rel=1e-10
        )
        assert len(d["successive_rates"][key]) == 2


def test_talk_table_rows_pair_ours_with_the_talks():
    table = talk_table(levels=(8, 12))
    # The talk's table runs the talk's scheme, whatever the library's default.
    assert table.to_dict()["settings"]["scheme"] == "lukyanov-vuik"
    assert table.to_dict()["settings"]["volumes"] == "voronoi"
    assert {s.volumes for s in table.studies} == {"voronoi"}
    assert [(r["tensor"], r["distribution"]) for r in table.rows] == [
        (t, d) for t in ("D", "N") for d in ("uniform", "weak", "high")
    ]
    for row in table.rows:
        assert row["talk"] == TALK_TABLE[(row["tensor"], row["distribution"])]
        for key in ("C_p", "alpha_p", "C_u", "alpha_u", "C_p_support", "C_u_support"):
            assert math.isfinite(row[key])
    assert TALK_TABLE[("D", "uniform")] == {
        "C_p": 0.348,
        "alpha_p": 1.991,
        "C_u": 0.325,
        "alpha_u": 1.891,
    }
    assert TALK_TABLE[("N", "high")] == {
        "C_p": 0.293,
        "alpha_p": 1.727,
        "C_u": 0.225,
        "alpha_u": 1.612,
    }


# ---- rates ------------------------------------------------------------------------------------


@pytest.mark.parametrize("tensor", ["D", "N"])
@pytest.mark.parametrize("scheme", ["lukyanov-vuik", "full-moment"])
def test_uniform_lattice_pressure_is_second_order(uniform, tensor, scheme):
    res = uniform[(tensor, scheme)]
    assert 1.9 <= res.rates["p"] <= UPPER
    assert res.errors[-1].e_p < 2e-3


@pytest.mark.parametrize("tensor", ["D", "N"])
@pytest.mark.parametrize("scheme", ["lukyanov-vuik", "full-moment"])
def test_uniform_lattice_quadratic_gradient_is_smaller_at_every_level(
    uniform, uniform_quadratic, tensor, scheme
):
    """The least-squares gradient (the solve default) removes the boundary-layer error of the SPH
    one.

    Its errors start lower, so the 20-40-80 slope is a little under 2 (measured 1.89-1.93; 20-160:
    1.94).
    """
    sph, quad = uniform[(tensor, scheme)], uniform_quadratic[(tensor, scheme)]
    assert quad.rates["p"] >= 1.85 and quad.rates["u"] >= 1.9
    for a, b in zip(sph.errors, quad.errors):
        assert b.e_p < a.e_p


@pytest.mark.parametrize("tensor", ["D", "N"])
@pytest.mark.parametrize("scheme", ["lukyanov-vuik", "full-moment"])
def test_uniform_lattice_flux_converges(uniform, tensor, scheme):
    # Measured 1.66-1.97: for N the flux error of the first interior layer is first order, which
    # costs the L2 rate; 1.5 is the band.
    assert 1.5 <= uniform[(tensor, scheme)].rates["u"] <= UPPER


@pytest.mark.parametrize("tensor", ["D", "N"])
def test_weak_jitter_lukyanov_vuik(weak, tensor):
    res = weak[(tensor, "lukyanov-vuik")]
    assert 0.9 * 1.97 <= res.rates["p"] <= UPPER  # theory §9: 1.97 / 1.77
    assert 0.9 * 1.77 <= res.rates["u"] <= UPPER


@pytest.mark.parametrize("tensor", ["D", "N"])
@pytest.mark.parametrize(
    ("scheme", "alpha_p", "alpha_u"), [("lukyanov-vuik", 1.72, 1.37), ("full-moment", 1.66, 1.38)]
)
def test_high_jitter_rates(high, tensor, scheme, alpha_p, alpha_u):
    # theory §9 (eta 2, Shepard volumes, levels 20-160): LV 1.72 / 1.37, full-moment 1.66 / 1.38.
    res = high[(tensor, scheme)]
    assert 0.9 * alpha_p <= res.rates["p"] <= UPPER
    assert (
        0.9 * alpha_u <= res.rates["u"] <= 2.6
    )  # the full-moment flux is poor at n = 20: steep apparent rate


@pytest.mark.parametrize("tensor", ["D", "N"])
def test_high_jitter_lukyanov_vuik_meets_the_goal_with_voronoi_volumes(high, tensor):
    # Measured 1.95 / 1.92 (D) and 1.94 / 1.93 (N) on levels 20-80; Shepard volumes: 1.78 / 1.80.
    res = high[(tensor, "lukyanov-vuik")]
    assert GOAL_HIGH["alpha_p"] <= res.rates["p"] <= UPPER
    assert GOAL_HIGH["alpha_u"] <= res.rates["u"] <= UPPER


@pytest.mark.parametrize(
    ("scheme", "alpha_p", "alpha_u"), [("lukyanov-vuik", 1.96, 1.71), ("full-moment", 2.05, 2.00)]
)
def test_smooth_map_rates(smooth, scheme, alpha_p, alpha_u):
    # theory §9 (smooth map 0.06, eta 2, Shepard volumes): LV 1.96 / 1.71, full-moment 2.05 / 2.00.
    res = smooth[("N", scheme)]
    assert 0.9 * alpha_p <= res.rates["p"] <= UPPER
    assert 0.9 * alpha_u <= res.rates["u"] <= UPPER


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("tensor", ["D", "N"])
def test_high_jitter_lukyanov_vuik_to_n_160(tensor, seed):
    """The talk's table to n = 160 (the default `anisph run` options): the goal on the highly
    distorted cloud, alpha_p >= 1.85 and alpha_u >= 1.75, at every seed, the flux still at the goal
    between the two finest levels.

    Measured (seeds 0-3, D and N): alpha_p 1.92-1.96, alpha_u 1.92-1.96, last alpha_u 1.85-1.96.
    With Shepard volumes: alpha_u 1.70-1.78, last 1.32-1.69; their error against the cells does not
    shrink with dx (tests/core/test_cloud.py, the second moment).
    """
    levels = (20, 40, 80, 160)
    res = convergence_study(
        get_case("seed", tensor=tensor), "lukyanov-vuik", "high", levels, seed=seed
    )
    assert res.volumes == "voronoi"
    assert GOAL_HIGH["alpha_p"] <= res.rates["p"] <= UPPER
    assert GOAL_HIGH["alpha_u"] <= res.rates["u"] <= UPPER
    assert res.successive_rates["u"][-1] >= GOAL_HIGH["alpha_u"]


@pytest.mark.slow
@pytest.mark.parametrize("tensor", ["D", "N"])
def test_shepard_volumes_cost_the_high_jitter_flux_its_order_at_n_160(tensor):
    """The cause the Voronoi volumes remove: the same clouds with Shepard volumes, the pressure
    as accurate (within 10 % at n = 160), the flux error at n = 160 over 1.3x larger (measured 1.56x
    (D) and 1.53x (N)) and its last rate below the goal (measured 1.51 / 1.53)."""
    levels = (20, 40, 80, 160)
    case = get_case("seed", tensor=tensor)
    cells = convergence_study(case, "lukyanov-vuik", "high", levels)
    shepard = convergence_study(case, "lukyanov-vuik", "high", levels, volumes="shepard")
    assert shepard.errors[-1].e_p == pytest.approx(cells.errors[-1].e_p, rel=0.1)
    assert shepard.errors[-1].e_u > 1.3 * cells.errors[-1].e_u
    assert (
        shepard.successive_rates["u"][-1] < GOAL_HIGH["alpha_u"] <= cells.successive_rates["u"][-1]
    )


def test_seed_3d_uniform_converges():
    # 3D lattice, full-moment at eta 1.3 (cheap); the levels are coarse, the fit pre-asymptotic.
    res = convergence_study(
        get_case("seed-3d", tensor="N"), "full-moment", "uniform", (6, 10, 14), eta=1.3
    )
    assert 1.8 <= res.rates["p"] <= UPPER
    assert res.errors[-1].e_p < 0.05


@pytest.fixture(scope="module")
def heterogeneous():
    return by_key(
        convergence_studies(
            ["smooth-heterogeneous"], ["lukyanov-vuik", "full-moment"], "uniform", LEVELS
        )
    )


@pytest.mark.parametrize(
    ("scheme", "alpha_u"), [("lukyanov-vuik", 1.5), ("full-moment", 0.9 * 1.9)]
)
def test_smooth_heterogeneous_tensor_is_second_order(heterogeneous, scheme, alpha_u):
    # theory §5.4: with the (div M).grad p term, full-moment reaches 2.0 / 1.9; a case source
    # without that term would stall e_p near 1e-3.
    res = heterogeneous[("M(x,y)", scheme)]
    assert 0.9 * 2.0 <= res.rates["p"] <= UPPER
    assert alpha_u <= res.rates["u"] <= UPPER
    assert res.errors[-1].e_p < 2e-3


def test_layered_medium_converges_at_first_order():
    # A coefficient jump inside the kernel support: first order in pressure; the tangential flux
    # jumps, so the flux converges like h^(1/2). g = 0 and b holds only O(1) boundary data while the
    # interior rows scale like m / h^2: SuperLU's true residual is ~1e-10, hence tol 1e-8.
    res = convergence_study("layered", "lukyanov-vuik", "uniform", LEVELS, tol=1e-8)
    assert 0.9 <= res.rates["p"] <= 1.5
    assert 0.4 <= res.rates["u"] <= 1.0
    assert res.errors[-1].e_p < 3e-3
