"""Wells of a problem: check_wells' errors, fixed-pressure and Peaceman wells in the system (the
rows -(L p) + WI/V p, an M-matrix), their rates (conservation, hand-solved chains, an
independent two-point solve), scaled clouds and the matrix-free refusal."""

from __future__ import annotations

import numpy as np
import pytest

import anisph
from anisph.system.wells import WellCondition, Wells, check_wells
from tests.operators.test_voronoi_grid import box_cells

# -- check_wells ---------------------------------------------------------------------------------


def test_check_wells_indices_masks_and_broadcast_index():
    mask = np.zeros(6, dtype=bool)
    mask[[1, 4]] = True
    wells = check_wells(
        [
            WellCondition("I", mask, 2, index=0.5),
            WellCondition("P", [[5], [0]], -1.0),
        ],
        6,
    )
    assert isinstance(wells, Wells)
    assert wells.names == ("I", "P")
    np.testing.assert_array_equal(wells.particles[0], [1, 4])
    np.testing.assert_array_equal(wells.particles[1], [5, 0])
    assert wells.pressure == (2.0, -1.0)
    np.testing.assert_array_equal(wells.index[0], [0.5, 0.5])  # one WI for every particle
    assert wells.index[1] is None
    assert wells.any_peaceman
    one = check_wells(WellCondition("F", [3], 1.0), 6)  # a single condition, not in a list
    assert one.names == ("F",) and not one.any_peaceman
    assert check_wells([], 6).names == ()
    assert WellCondition("A", [0], 1.0, [1.0]).peaceman
    assert not WellCondition("A", [0], 1.0).peaceman


def test_held_and_terms_by_hand():
    # Fixed: F holds 0 and 2 at 3; G holds 4 at 5. Peaceman: A (WI 1, 2 at particles 1, 3;
    # p_bh 10), B (WI 4 at particle 1, p_bh -1): two Peaceman wells may share a particle.
    # sum WI = [0, 5, 0, 2, 0], sum WI p_bh = [0, 10 - 4, 0, 20, 0].
    wells = check_wells(
        [
            WellCondition("F", [0, 2], 3.0),
            WellCondition("G", [4], 5.0),
            WellCondition("A", [1, 3], 10.0, [1.0, 2.0]),
            WellCondition("B", [1], -1.0, [4.0]),
        ],
        5,
    )
    mask, values = wells.held(5)
    np.testing.assert_array_equal(mask, [True, False, True, False, True])
    np.testing.assert_array_equal(values, [3.0, 0.0, 3.0, 0.0, 5.0])
    index, inflow = wells.terms(5)
    np.testing.assert_array_equal(index, [0.0, 5.0, 0.0, 2.0, 0.0])
    np.testing.assert_array_equal(inflow, [0.0, 6.0, 0.0, 20.0, 0.0])


@pytest.mark.parametrize(
    "wells, error, message",
    [
        ([object()], TypeError, "wells: expected WellCondition items, got object"),
        (
            [WellCondition("A", [0], 1.0), WellCondition("A", [1], 0.0)],
            ValueError,
            "wells: two wells are named 'A'",
        ),
        (
            [WellCondition("A", [5], 1.0)],
            ValueError,
            r"well 'A': particle numbers must lie in \[0, 5\)",
        ),
        ([WellCondition("A", [-1], 1.0)], ValueError, r"must lie in \[0, 5\)"),
        ([WellCondition("A", np.zeros(0, int), 1.0)], ValueError, "well 'A': no particles"),
        ([WellCondition("A", np.zeros(5, bool), 1.0)], ValueError, "well 'A': no particles"),
        ([WellCondition("A", np.ones(4, bool), 1.0)], ValueError, r"a mask must have shape \(5,\)"),
        (
            [WellCondition("A", [0.5], 1.0)],
            TypeError,
            "particles must be integer indices or a mask",
        ),
        ([WellCondition("A", [0], np.nan)], ValueError, "well 'A': pressure must be finite"),
        ([WellCondition("A", [0], np.inf, 1.0)], ValueError, "pressure must be finite"),
        (
            [WellCondition("A", [0, 1], 1.0, [1.0, 2.0, 3.0])],
            ValueError,
            r"well 'A': 3 well indices for 2 particles \(one per particle\)",
        ),
        (
            [WellCondition("A", [0, 1], 1.0, [1.0, -1e-9])],
            ValueError,
            "well 'A': well indices must be finite and >= 0",
        ),
        ([WellCondition("A", [0], 1.0, np.nan)], ValueError, "must be finite and >= 0"),
        (
            [WellCondition("A", [0, 3], 1.0), WellCondition("B", [3], 0.0)],
            ValueError,
            "well 'B': particle 3 is also held by well 'A'",
        ),
    ],
)
def test_check_wells_errors(wells, error, message):
    with pytest.raises(error, match=message):
        check_wells(wells, 5)


def test_a_fixed_wells_particle_is_in_no_other_well():
    # Its row is an identity row: a second fixed well's reaction or a Peaceman term there could
    # not be told apart or would not act.
    with pytest.raises(ValueError, match="particle 0 is also held by well 'A'"):
        check_wells([WellCondition("A", [0], 1.0), WellCondition("B", [0], 1.0)], 2)
    with pytest.raises(ValueError, match="particle 0 is held at a fixed pressure by well 'A'"):
        check_wells([WellCondition("A", [0], 1.0), WellCondition("B", [0], 0.0, 1.0)], 2)


# -- problems with wells ---------------------------------------------------------------------------


def chain(n=3, perm=None):
    """n unit cells in 1D, faces T = k_a k_b / (k_a + k_b) / (1/2) (two halves k / (1/2))."""
    return box_cells((n,), (1.0,), np.ones((n, 1)) if perm is None else perm)


def test_peaceman_chain_by_hand():
    # 3 unit cells, k = 1: T = 1 between neighbours, V = 1. Injector WI 2 at cell 0 (p_bh 1),
    # producer WI 1 at cell 2 (p_bh 0):
    #   cell 0: (p0 - p1) = 2 (1 - p0),  cell 1: 2 p1 = p0 + p2,  cell 2: (p2 - p1) = -p2
    # so p1 = 2 p2, p0 = 3 p2, 7 p2 = 2: p = (6, 4, 2)/7; rates 2 (1 - 6/7) = 2/7 and -2/7.
    cloud, tensors = chain()
    wells = [WellCondition("I", [0], 1.0, 2.0), WellCondition("P", [2], 0.0, 1.0)]
    problem = anisph.Problem(cloud, tensors, wells=wells)
    assert not problem.pure_neumann
    assert not problem.dirichlet_mask.any() and problem.unknown_mask.all()
    np.testing.assert_array_equal(problem.well_index, [2.0, 0.0, 1.0])
    np.testing.assert_array_equal(problem.well_inflow, [2.0, 0.0, 0.0])
    sol = anisph.solve(problem, solver="direct")
    np.testing.assert_allclose(sol.pressure, np.array([6.0, 4.0, 2.0]) / 7, rtol=1e-14)
    assert sol.well_rates == pytest.approx({"I": 2 / 7, "P": -2 / 7}, rel=1e-13)
    # A = -L + diag(WI / V): [[1 + 2, -1, 0], [-1, 2, -1], [0, -1, 1 + 1]].
    np.testing.assert_allclose(
        sol.matrix.toarray(), [[3.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 2.0]], atol=1e-14
    )
    np.testing.assert_allclose(sol.rhs, [2.0, 0.0, 0.0], atol=1e-15)
    # The balance at each particle: the outflow of a Peaceman cell is its production.
    np.testing.assert_allclose(sol.outflow, [-2 / 7, 0.0, 2 / 7], atol=1e-14)


def test_fixed_chain_by_hand():
    # Cell 0 held at 1, cell 2 at 0: p1 = 1/2, the held cells' reactions -1/2 and 1/2: the
    # injector's rate (into the medium) is 1/2.
    cloud, tensors = chain()
    wells = [WellCondition("I", [0], 1.0), WellCondition("P", np.arange(3) == 2, 0.0)]
    problem = anisph.Problem(cloud, tensors, wells=wells)
    np.testing.assert_array_equal(problem.dirichlet_mask, [True, False, True])
    np.testing.assert_array_equal(problem.dirichlet_values, [1.0, 0.0])
    assert problem.well_index is None
    sol = anisph.solve(problem, solver="direct")
    np.testing.assert_allclose(sol.pressure, [1.0, 0.5, 0.0], atol=1e-15)
    assert sol.well_rates == pytest.approx({"I": 0.5, "P": -0.5}, rel=1e-13)
    assert sol.well_rates["I"] == pytest.approx(-sol.boundary_flux([0]), rel=1e-15)


def test_mixed_chain_by_hand():
    # Cell 0 held at 1, a Peaceman producer WI 1 at cell 2 (p_bh 0):
    #   cell 1: (p1 - 1) + (p1 - p2) = 0,  cell 2: (p2 - p1) = -p2  ->  p = (1, 2/3, 1/3),
    # rates: the held cell's 1 (1 - 2/3) = 1/3 in, 1 (0 - 1/3) out.
    cloud, tensors = chain()
    wells = [WellCondition("F", [0], 1.0), WellCondition("P", [2], 0.0, [1.0])]
    sol = anisph.solve(anisph.Problem(cloud, tensors, wells=wells), solver="direct")
    np.testing.assert_allclose(sol.pressure, [1.0, 2 / 3, 1 / 3], rtol=1e-14)
    assert sol.well_rates == pytest.approx({"F": 1 / 3, "P": -1 / 3}, rel=1e-13)


def test_masks_and_indices_give_the_same_problem():
    cloud, tensors = box_cells((5, 4), (1.0, 2.0), np.exp(np.linspace(-1, 2, 40)).reshape(20, 2))
    inj = np.zeros(20, dtype=bool)
    inj[[0, 5]] = True
    by_mask = [
        WellCondition("I", inj, 1.0, [0.3, 0.4]),
        WellCondition("P", np.arange(20) == 19, 0.0),
    ]
    by_index = [WellCondition("I", [0, 5], 1.0, [0.3, 0.4]), WellCondition("P", [19], 0.0)]
    a = anisph.solve(anisph.Problem(cloud, tensors, wells=by_mask), solver="direct")
    b = anisph.solve(anisph.Problem(cloud, tensors, wells=by_index), solver="direct")
    np.testing.assert_array_equal(a.pressure, b.pressure)
    assert a.well_rates == b.well_rates


def two_point_reference(shape, h, perm, wi, p_bh, source):
    """An independent two-point solve on the box of box_cells (face by face in Python): faces
    between neighbours along axis a, T = (A / (h_a / 2)) k_a k_b / (k_a + k_b) in series, rows
    sum_J T (p_I - p_J) + WI_I p_I = g_I V + WI_I p_bh,I."""
    shape = tuple(shape)
    n = int(np.prod(shape))
    number = np.arange(n).reshape(shape, order="F")
    vol = float(np.prod(h))
    a = np.diag(wi).astype(float)
    for axis in range(len(shape)):
        area = vol / h[axis]
        for idx in np.ndindex(*shape):
            if idx[axis] + 1 == shape[axis]:
                continue
            jdx = list(idx)
            jdx[axis] += 1
            i, j = number[idx], number[tuple(jdx)]
            ki, kj = perm[i, axis], perm[j, axis]
            t = 1.0 / (h[axis] / 2 / (area * ki) + h[axis] / 2 / (area * kj))
            a[i, i] += t
            a[j, j] += t
            a[i, j] -= t
            a[j, i] -= t
    return np.linalg.solve(a, source * vol + wi * p_bh), a


@pytest.mark.parametrize("shape, h", [((6, 5), (2.0, 1.0)), ((4, 3, 3), (1.0, 3.0, 0.5))])
def test_peaceman_only_box_agrees_with_an_independent_two_point_solve(shape, h):
    rng = np.random.default_rng(11)
    n, d = int(np.prod(shape)), len(shape)
    perm = np.exp(rng.normal(0, 1.5, (n, d)))
    cloud, tensors = box_cells(shape, h, perm)
    wells = [
        WellCondition("I1", [0], 5.0, [0.7]),
        WellCondition("I2", [n // 2, n // 2 + 1], 3.0, [0.2, 1.1]),
        WellCondition("P", [n - 1], -2.0, [2.5]),
    ]
    source = rng.normal(size=n)
    problem = anisph.Problem(cloud, tensors, source=source, wells=wells)
    sol = anisph.solve(problem, scheme="voronoi", solver="direct")
    wi = np.zeros(n)
    p_bh = np.zeros(n)
    for w in wells:
        wi[w.particles] += w.index
        p_bh[w.particles] = w.pressure
    p, a = two_point_reference(shape, h, perm, wi, p_bh, source)
    np.testing.assert_allclose(sol.pressure, p, rtol=1e-11, atol=1e-11)
    # Peaceman rates are WI (p_bh - p); all of them and the sources balance: sum q = -sum g V.
    rates = sol.well_rates
    for w in wells:
        expected = np.sum(np.asarray(w.index) * (w.pressure - p[w.particles]))
        assert rates[w.name] == pytest.approx(expected, rel=1e-10)
    vol = float(np.prod(h))
    assert sum(rates.values()) == pytest.approx(-source.sum() * vol, rel=1e-10)
    # The system is the reference's divided by the volumes.
    np.testing.assert_allclose(sol.matrix.toarray() * vol, a, atol=1e-12 * np.abs(a).max())


def test_peaceman_system_is_an_m_matrix_and_conserves():
    rng = np.random.default_rng(2)
    shape, h = (7, 6, 2), (1.0, 2.0, 0.5)
    n = 84
    cloud, tensors = box_cells(shape, h, np.exp(rng.normal(0, 2.0, (n, 3))))
    wells = [
        WellCondition("I", [0, 42], 1.0, [0.5, 0.25]),
        WellCondition("P1", [41], 0.0, [1.0]),
        WellCondition("P2", [83], 0.2, [3.0]),
    ]
    problem = anisph.Problem(cloud, tensors, wells=wells)
    sol = anisph.solve(problem, solver="direct")
    assert sol.scheme == "voronoi"
    a = sol.matrix.toarray()
    off = a - np.diag(np.diag(a))
    assert np.all(off <= 0.0)  # Z-matrix
    assert np.all(np.diag(a) > 0.0)
    wi_over_v = problem.well_index / cloud.volumes
    np.testing.assert_allclose(a.sum(axis=1), wi_over_v, atol=1e-13 * np.abs(a).max())
    assert np.count_nonzero(wi_over_v) == 4
    # V A is symmetric positive definite: a nonsingular M-matrix (A^-1 >= 0).
    va = a * cloud.volumes[:, None]
    np.testing.assert_allclose(va, va.T, atol=1e-13 * np.abs(va).max())
    assert np.linalg.eigvalsh(0.5 * (va + va.T)).min() > 0
    assert np.all(np.linalg.inv(a) >= -1e-12 * np.abs(np.linalg.inv(a)).max())
    # No source: the rates balance, the pressure lies between the wells' pressures.
    rates = sol.well_rates
    assert rates["I"] > 0 and rates["P1"] < 0
    assert sum(rates.values()) == pytest.approx(0.0, abs=1e-12 * rates["I"])
    assert 0.0 < sol.pressure.min() and sol.pressure.max() < 1.0
    # The outflow at each particle is its production: minus the Peaceman inflow there.
    inflow = problem.well_inflow - problem.well_index * sol.pressure
    np.testing.assert_allclose(sol.outflow, -inflow, atol=1e-12 * rates["I"])


def test_fixed_well_rates_are_minus_the_reactions():
    rng = np.random.default_rng(4)
    cloud, tensors = box_cells((6, 5), (1.0, 1.0), np.exp(rng.normal(0, 1, (30, 2))))
    wells = [WellCondition("I", [0, 1], 2.0), WellCondition("P", [29], 0.5, [1.5])]
    sol = anisph.solve(anisph.Problem(cloud, tensors, wells=wells), solver="direct")
    rates = sol.well_rates
    assert rates["I"] == pytest.approx(-sol.boundary_flux([0, 1]), rel=1e-14)
    assert rates["I"] == pytest.approx(-sol.outflow[[0, 1]].sum(), rel=1e-14)
    assert rates["P"] == pytest.approx(1.5 * (0.5 - sol.pressure[29]), rel=1e-13)
    assert rates["I"] + rates["P"] == pytest.approx(0.0, abs=1e-12 * rates["I"])


def test_a_problem_without_wells_has_no_rates():
    cloud, tensors = chain()
    sol = anisph.solve(
        anisph.Problem(cloud, tensors, dirichlet=1.0, dirichlet_on=np.arange(3) == 0)
    )
    assert sol.well_rates == {}


def test_peaceman_wells_with_neumann_data_are_not_pure_neumann():
    cloud = anisph.lattice((9, 9))
    neumann = anisph.Problem(cloud, 1.0, neumann=0.0)
    assert neumann.pure_neumann
    wells = [WellCondition("I", [40], 1.0, 1.0)]
    with_wells = anisph.Problem(cloud, 1.0, neumann=0.0, wells=wells)
    assert not with_wells.pure_neumann
    fixed = anisph.Problem(cloud, 1.0, neumann=0.0, wells=[WellCondition("F", [40], 1.0)])
    assert not fixed.pure_neumann and fixed.dirichlet_mask.sum() == 1


def test_problem_well_errors():
    cloud, tensors = chain()
    with pytest.raises(ValueError, match="the problem needs Dirichlet or Neumann data or wells"):
        anisph.Problem(cloud, tensors)
    with pytest.raises(
        ValueError, match="particle 0 is in a fixed-pressure well and also a Dirichlet"
    ):
        anisph.Problem(
            cloud,
            tensors,
            dirichlet=1.0,
            dirichlet_on=np.arange(3) == 0,
            wells=[WellCondition("F", [0], 1.0)],
        )
    lattice = anisph.lattice((5, 5))
    with pytest.raises(
        ValueError, match="in a fixed-pressure well and also a Dirichlet or Neumann"
    ):
        anisph.Problem(lattice, 1.0, neumann=0.0, wells=[WellCondition("F", [0], 1.0)])
    with pytest.raises(ValueError, match="two wells are named 'W'"):
        anisph.Problem(cloud, tensors, wells=[WellCondition("W", [0], 1.0)] * 2)


def test_a_well_term_on_a_row_it_cannot_act_on_is_refused():
    """A Peaceman connection at a particle held by a fixed well, or with Dirichlet data, sits on
    an identity row: counting its rate would break the balance (rates summing to -1 on this
    chain), so the problem refuses it; so does a second well holding the same particle."""
    cloud, tensors = chain()
    with pytest.raises(ValueError, match="held at a fixed pressure by well 'F'"):
        anisph.Problem(
            cloud,
            tensors,
            wells=[WellCondition("F", [0], 1.0), WellCondition("P", [0, 2], 0.0, 1.0)],
        )
    with pytest.raises(ValueError, match="also held by well 'F'"):
        anisph.Problem(
            cloud, tensors, wells=[WellCondition("F", [0], 1.0), WellCondition("G", [0], 1.0)]
        )
    held = np.array([True, False, False])
    with pytest.raises(ValueError, match="particle 0 has a Peaceman well connection and Dirichlet"):
        anisph.Problem(
            cloud,
            tensors,
            dirichlet=1.0,
            dirichlet_on=held,
            wells=[WellCondition("P", [0, 2], 0.0, 1.0)],
        )


# -- scaled clouds -------------------------------------------------------------------------------


def test_reference_problem_divides_the_well_indices_by_det_s():
    cloud = anisph.lattice((9, 9), [0.0, 0.0], [16.0, 8.0]).replace(scale=[2.0, 1.0])
    wells = [WellCondition("I", [40], 1.0, 0.8), WellCondition("F", [41], 0.5)]
    problem = anisph.Problem(cloud, np.diag([3.0, 1.0]), dirichlet=0.0, wells=wells)
    ref = problem.reference()
    assert ref.wells.names == ("I",)  # the fixed well's particle is a Dirichlet particle there
    np.testing.assert_allclose(ref.wells.index[0], [0.4], rtol=1e-15)
    np.testing.assert_array_equal(ref.dirichlet_mask, problem.dirichlet_mask)
    assert ref.dirichlet_values[np.flatnonzero(ref.dirichlet_mask) == 41] == 0.5


@pytest.mark.parametrize(
    "scheme, upper, scale",
    [
        # voronoi on a rectangular lattice with a diagonal mobility is two-point: invariant under
        # the stretch; an isotropic stretch leaves any scheme's kernels alike.
        ("voronoi", [32.0, 16.0], [2.0, 1.0]),
        (None, [16.0, 16.0], [2.0, 2.0]),
    ],
)
def test_scaled_cloud_gives_the_unscaled_rates(scheme, upper, scale):
    plain = anisph.lattice((17, 17), [0.0, 0.0], upper)
    centre = int(np.argmin(np.linalg.norm(plain.points - np.divide(upper, 2), axis=1)))
    corner = 17 + 1  # the first interior particle

    def rates(cloud):
        wells = [WellCondition("I", [centre], 1.0, 0.8), WellCondition("P", [corner], 0.0, 2.0)]
        problem = anisph.Problem(cloud, np.diag([3.0, 1.0]), dirichlet=0.0, wells=wells)
        kw = {} if scheme is None else {"scheme": scheme}
        sol = anisph.solve(problem, tol=1e-12, **kw)
        return sol.well_rates, sol.pressure

    r0, p0 = rates(plain)
    r1, p1 = rates(plain.replace(scale=scale))
    np.testing.assert_allclose(p1, p0, rtol=1e-9, atol=1e-11)
    assert r1 == pytest.approx(r0, rel=1e-9)
    assert r0["I"] > 0 and r0["P"] < 0


# -- matrix-free -----------------------------------------------------------------------------------


def test_matrix_free_refuses_peaceman_wells():
    cloud = anisph.lattice((9, 9))
    mobility = np.array([[2.0, 0.7], [0.7, 1.0]])
    fixed = anisph.Problem(cloud, mobility, dirichlet=0.0, wells=[WellCondition("F", [40], 1.0)])
    sol = anisph.solve(fixed, scheme="lukyanov-vuik", matrix_free=True)
    assert sol.info["matrix_free"] and sol.well_rates["F"] > 0
    peaceman = anisph.Problem(
        cloud, mobility, dirichlet=0.0, wells=[WellCondition("I", [40], 1.0, 0.5)]
    )
    message = "Peaceman wells need an assembled operator: solve with matrix_free=False"
    with pytest.raises(ValueError, match=message):
        anisph.solve(peaceman, scheme="lukyanov-vuik", matrix_free=True)


# -- rate control ----------------------------------------------------------------------------------


def test_a_rate_controlled_well_takes_the_pressure_that_gives_its_rate():
    """Solve at bottom-hole pressures, read the injector's rate, then prescribe that rate: the
    solve finds the same bottom-hole pressure and pressure field (superposition, 2 solves)."""
    rng = np.random.default_rng(1)
    cloud, tensors = box_cells((8, 6), (1.0, 1.0), np.exp(rng.normal(0, 1, (48, 2))))
    by_pressure = [WellCondition("I", [0, 1], 2.5, [0.5, 0.2]), WellCondition("P", [47], 0.0, 0.7)]
    first = anisph.solve(anisph.Problem(cloud, tensors, wells=by_pressure), tol=1e-12)
    q = first.well_rates["I"]
    by_rate = [
        WellCondition("I", [0, 1], None, [0.5, 0.2], rate=q),
        WellCondition("P", [47], 0.0, 0.7),
    ]
    second = anisph.solve(anisph.Problem(cloud, tensors, wells=by_rate), tol=1e-12)
    assert second.well_pressures["I"] == pytest.approx(2.5, rel=1e-10)
    assert second.well_rates["I"] == pytest.approx(q, rel=1e-10)
    assert sum(second.well_rates.values()) == pytest.approx(0.0, abs=1e-10)
    np.testing.assert_allclose(second.pressure, first.pressure, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(second.matrix @ second.pressure, second.rhs, atol=1e-10)


def test_rate_control_errors():
    cloud, tensors = chain()
    with pytest.raises(ValueError, match="give either a pressure or a rate"):
        check_wells([WellCondition("I", [0], 1.0, 1.0, rate=2.0)], 3)
    with pytest.raises(ValueError, match="give either a pressure or a rate"):
        check_wells([WellCondition("I", [0], None, 1.0)], 3)
    with pytest.raises(ValueError, match="a rate needs well indices"):
        check_wells([WellCondition("I", [0], None, rate=2.0)], 3)
    # Only rates: the pressure level is not determined.
    wells = [
        WellCondition("I", [0], None, 1.0, rate=1.0),
        WellCondition("P", [2], None, 1.0, rate=-1.0),
    ]
    with pytest.raises(ValueError, match="give one well a pressure"):
        anisph.solve(anisph.Problem(cloud, tensors, wells=wells), solver="direct")
