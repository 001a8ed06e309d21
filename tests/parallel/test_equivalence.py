"""The distributed solve is the serial one: for every scheme and every communicator size, the
pressure equals :func:`anisph.solve`'s to 1e-8 relative, on a 2D and a 3D case, a case with
Neumann rows and a heterogeneous one; the gathered matrix equals the serial matrix entry by
entry. ntpfa's Picard iteration, distributed, reaches the serial pressure with the serial
diagnostics, on FVCA5 test 5, a medium whose principal directions turn at a jump (auto's
choice) and in 3D."""

from __future__ import annotations

import warnings
from functools import cache

import numpy as np
import pytest

import anisph
from anisph.core.exceptions import AnisphWarning, SolverError
from anisph.operators import AUTO, SCHEMES, get_scheme
from anisph.operators.ntpfa import NTPFA

from .conftest import SIZES, needs_mpi, split

pytestmark = needs_mpi

TOL = 1e-8
"""Relative agreement of the pressures (max norm)."""


def _seed_2d() -> anisph.Problem:
    return anisph.cases.get_case("seed").problem(anisph.jitter(anisph.lattice((13, 13)), 0.3))


def _seed_3d() -> anisph.Problem:
    cloud = anisph.jitter(anisph.lattice((6, 6, 6)), 0.2, seed=3)
    return anisph.cases.get_case("seed-3d").problem(cloud)


def _neumann() -> anisph.Problem:
    case = anisph.cases.get_case("seed")
    return anisph.Problem(
        anisph.jitter(anisph.lattice((13, 13)), 0.25, seed=1),
        mobility=case.mobility,
        source=case.source,
        dirichlet=case.pressure,
        neumann=lambda p, n: np.einsum("nd,nd->n", case.flux(p), n),
        neumann_on=lambda p: p[:, 0] > 1 - 1e-9,
        exact_pressure=case.pressure,
    )


def _layered() -> anisph.Problem:
    return anisph.cases.get_case("layered").problem(
        anisph.jitter(anisph.lattice((15, 15)), 0.25, seed=2)
    )


def _strong() -> anisph.Problem:
    # FVCA5 test 3 (anisotropy 1e-3 at 40 deg): mfdm's rows reach 2.5 times the 7.8 dx width of
    # the tensor's lattice stencil, far beyond its 6 dx floor.
    return anisph.cases.get_case("fvca5-3").problem(
        anisph.jitter(anisph.lattice((17, 17)), 0.3, seed=4)
    )


def _disc() -> anisph.Problem:
    # A cloud that carries its domain: voronoi clips its cells by the circle, mfdm's boundary
    # points are its rays' exits through it.
    cloud = anisph.fill(anisph.domains.disc((0.5, 0.5), 0.5), 0.07, jitter=0.3, seed=5)
    return anisph.cases.get_case("seed").problem(cloud)


def _tangents() -> anisph.Problem:
    # The disc's particles and normals without the domain: the boundary's tangent planes.
    cloud = anisph.fill(anisph.domains.disc((0.5, 0.5), 0.5), 0.07, jitter=0.3, seed=6)
    return anisph.cases.get_case("seed").problem(cloud.replace(domain=None))


def _graded() -> anisph.Problem:
    # Ten times coarser at one side than at the other: one smoothing length per particle.
    box = anisph.domains.Box((0.0, 0.0), (1.0, 1.0))
    cloud = anisph.fill(box, lambda x: 0.02 * (1 + 9 * x[:, 0] ** 2), jitter=0.3)
    return anisph.cases.get_case("seed").problem(cloud)


def _fvca5(jitter: float) -> anisph.Problem:
    # 33 x 33: the parts are wider than ntpfa's 10 dx halo, so that its reach is tested.
    cloud = anisph.lattice((33, 33))
    if jitter:
        cloud = anisph.jitter(cloud, jitter, seed=1)
    return anisph.cases.get_case("fvca5-5").problem(cloud)


def _tensor(degrees: float, eigenvalues: tuple[float, ...]) -> np.ndarray:
    t = np.radians(degrees)
    r = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    return r @ np.diag(eigenvalues) @ r.T


def _turning() -> anisph.Problem:
    # M jumps at y = 0.41, off the faces, and its principal directions turn there (the serial
    # ntpfa tests' tensors): auto takes ntpfa. The round-off threshold of the residual parts read
    # over a rank's ghosts' sides too put it 1.4e-7 off.
    lower, upper = _tensor(-20.0, (1.0, 1e-2)), _tensor(50.0, (5.0, 0.5))

    def mobility(x):
        return np.where((x[:, 1] > 0.41)[:, None, None], upper, lower)

    def source(x):
        return np.exp(-20.0 * np.sum((x - 0.5) ** 2, axis=1))

    cloud = anisph.jitter(anisph.lattice((33, 33)), 0.3, seed=2)
    return anisph.Problem(cloud, mobility, source=source, dirichlet=lambda x: x[:, 0])


def _turning_3d() -> anisph.Problem:
    rng = np.random.default_rng(0)
    below, above = (a @ a.T + 0.05 * np.eye(3) for a in rng.normal(size=(2, 3, 3)))

    def mobility(x):
        return np.where((x[:, 2] > 0.43)[:, None, None], above, below)

    cloud = anisph.jitter(anisph.lattice((12, 12, 12)), 0.2, seed=3)
    return anisph.Problem(cloud, mobility, source=1.0, dirichlet=lambda x: x[:, 0] + x[:, 1])


CASES = {
    "2d": _seed_2d,
    "disc": _disc,
    "tangents": _tangents,
    "3d": _seed_3d,
    "neumann": _neumann,
    "layered": _layered,
    "strong": _strong,
    "graded": _graded,
}

NONLINEAR_CASES = {
    "fvca5": lambda: _fvca5(0.0),
    "fvca5-jitter": lambda: _fvca5(0.3),
    "turning": _turning,
    "turning-3d": _turning_3d,
}
"""ntpfa's own cases (not in the slow run of every scheme on :data:`CASES`)."""


@cache
def problem(name: str) -> anisph.Problem:
    return {**CASES, **NONLINEAR_CASES}[name]()


@cache
def serial(name: str, scheme: str) -> anisph.Solution:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AnisphWarning)
        return anisph.solve(problem(name), scheme=scheme, tol=1e-12)


def matrix_tol(scheme: str) -> float:
    """Agreement of the gathered matrix: a nonlinear scheme's is A(p) at its fixed point, whose
    pressure agrees to the Picard tolerance's effect, not to round-off."""
    if scheme != AUTO and get_scheme(scheme).capabilities.nonlinear:
        return 1e-10
    if scheme == "high-order":
        # A part sums each row's moments over its pairs in another order; the degree-4 fit
        # amplifies that rounding by its condition number (up to 1e6).
        return 1e-10
    return 1e-12


def test_variable_smoothing_of_a_distributed_problem_is_refused():
    # Variable lengths are those of the whole cloud (grown where neighbours are degenerate):
    # a problem held in parts has no rank that sees it.
    comm = split(1)
    if comm is None:
        return
    distributed = anisph.parallel.DistributedProblem.from_problem(problem("graded"), comm)
    with pytest.raises(ValueError, match="need the whole cloud"):
        anisph.parallel.solve(distributed, scheme="full-moment", comm=comm)
    comm.Free()


def agreement(name: str, scheme: str, size: int, **options):
    """(max |p - p_serial| / max |p_serial|, the same for the matrix and the right-hand side, the
    solve's info, the serial solve's info) on the world's first ``size`` ranks; None on the
    others."""
    comm = split(size)
    if comm is None:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AnisphWarning)
        solution = anisph.parallel.solve(
            problem(name), scheme=scheme, tol=1e-12, comm=comm, keep_system=True, **options
        )
    gathered = solution.gather()
    system = solution.gather_system()
    result = None
    if comm.Get_rank() == 0:
        reference = serial(name, scheme)
        dp = np.abs(gathered["pressure"] - reference.pressure).max()
        matrix, rhs = system
        dA = abs(matrix - reference.matrix).max() / abs(reference.matrix).max()
        db = np.abs(rhs - reference.rhs).max() / max(np.abs(reference.rhs).max(), 1.0)
        result = (dp / np.abs(reference.pressure).max(), dA, db, reference.info)
    dp, dA, db, reference_info = comm.bcast(result, root=0)
    comm.Free()
    return dp, dA, db, solution.info, reference_info


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("scheme", ["brookshaw", "lukyanov-vuik"])
def test_pressure_and_matrix_equal_the_serial_ones(scheme, size):
    found = agreement("2d", scheme, size)
    if found is None:
        return
    dp, dA, db, info, _ = found
    assert dp < TOL
    assert dA < 1e-12 and db < 1e-12
    assert info["ranks"] == size and sum(info["owned"]) == problem("2d").cloud.n


@pytest.mark.slow
@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("scheme", [*SCHEMES, AUTO])
def test_every_scheme_and_case_equals_serial(scheme, case, size):
    found = agreement(case, scheme, size)
    if found is None:
        return
    dp, dA, db, info, reference = found
    assert dp < TOL, f"{scheme} on {case}, {size} ranks: pressure off by {dp:.2g}"
    tol = matrix_tol(reference["scheme"])
    assert dA < tol, f"{scheme} on {case}, {size} ranks: matrix off by {dA:.2g}"
    assert db < tol
    assert info["scheme"] == reference["scheme"]


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("scheme", ["voronoi", "mfdm"])
@pytest.mark.parametrize("case", ["disc", "tangents"])
def test_a_domain_travels_with_the_parts(case, scheme, size):
    found = agreement(case, scheme, size)
    if found is None:
        return
    dp, dA, db, _, _ = found
    assert dp < TOL and dA < 1e-12 and db < 1e-12


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("scheme", ["full-moment", "lukyanov-vuik"])
def test_variable_smoothing_equals_serial(scheme, size):
    found = agreement("graded", scheme, size)
    if found is None:
        return
    dp, dA, db, info, reference = found
    assert info["smoothing"] == "variable" == reference["smoothing"]
    assert dp < TOL and dA < 1e-12 and db < 1e-12


@pytest.mark.parametrize("size", SIZES)
def test_mfdm_halo_follows_the_anisotropy(size):
    found = agreement("strong", "mfdm", size)
    if found is None:
        return
    dp, dA, _, _, _ = found
    assert dp < TOL and dA < 1e-12


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize(("case", "scheme"), [("2d", "full-moment"), ("layered", "voronoi")])
def test_amg_solves_agree_with_the_direct_serial_solve(case, scheme, size):
    found = agreement(case, scheme, size, solver="amg")
    if found is None:
        return
    dp, _, _, info, _ = found
    assert dp < TOL
    assert info["ksp_type"] == ("cg" if scheme == "voronoi" else "gmres")
    assert info["iterations"] > 1
    assert info["residual"] <= max(1e-12, info["residual_floor"])


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("case", list(NONLINEAR_CASES))
def test_ntpfa_iterates_to_the_serial_pressure(case, size):
    # The turning medium by auto's choice, the others by name.
    scheme = AUTO if case == "turning" else "ntpfa"
    found = agreement(case, scheme, size)
    if found is None:
        return
    dp, dA, db, info, reference = found
    assert info["scheme"] == reference["scheme"] == "ntpfa"
    assert dp < TOL, f"{case}, {size} ranks: pressure off by {dp:.2g}"
    assert dA < matrix_tol("ntpfa") and db < matrix_tol("ntpfa")
    # Faces, fallbacks and the last iterate's combinations counted over the whole cloud.
    assert info["ntpfa"] == reference["ntpfa"]
    assert info["ntpfa"]["faces"] > 0 and info["ntpfa"]["nonlinear"] > 0
    # The same iteration: the residuals are global norms, Anderson's least squares global.
    picard, serial_picard = info["picard"], reference["picard"]
    assert picard["iterations"] > 1
    assert abs(picard["iterations"] - serial_picard["iterations"]) <= 1
    assert picard["residual"] <= get_scheme("ntpfa").options().picard_tol
    assert info["residual"] == picard["residual"]


@pytest.mark.parametrize("size", SIZES)
def test_a_part_of_a_3d_cloud_has_the_whole_clouds_cones(size, monkeypatch):
    # At 12^3 the 10 dx halo holds every particle; 5 dx (enough, measured) leaves the parts
    # their own triangulations. Their boundary cells must then take the whole cloud's faces
    # (not its slivers, which a part resolves otherwise: 1e-5 off with them) and cones (ties
    # between candidates broken alike).
    monkeypatch.setattr(NTPFA, "reach", lambda self, options, reach: 5.0)
    found = agreement("turning-3d", "ntpfa", size)
    if found is None:
        return
    dp, dA, _, info, reference = found
    assert dp < TOL and dA < matrix_tol("ntpfa")
    assert info["ntpfa"] == reference["ntpfa"]
    if size > 1:
        seen = np.add(info["owned"], info["ghosts"])
        assert info["halo_width"] == 5.0 and (seen < problem("turning-3d").cloud.n).all()


@pytest.mark.parametrize("size", SIZES)
def test_ntpfa_raises_where_picard_does_not_converge(size):
    comm = split(size)
    if comm is None:
        return
    options = dict(scheme="ntpfa", picard_maxiter=2, anderson=0)
    with pytest.raises(SolverError, match="did not converge") as caught:
        anisph.parallel.solve(problem("fvca5"), comm=comm, **options)
    with pytest.raises(SolverError, match="did not converge") as serially:
        anisph.solve(problem("fvca5"), **options)
    comm.Free()
    assert len(caught.value.residuals) == 3
    assert np.allclose(caught.value.residuals, serially.value.residuals, rtol=1e-8)


@pytest.mark.parametrize("size", SIZES)
def test_high_order_counts_its_lowered_rows_once(size):
    # Each part counts its owned rows only (a ghost's fit is cut by the halo): the sums are the
    # serial counts, and the box's corners are among them.
    found = agreement("2d", "high-order", size)
    if found is None:
        return
    dp, dA, db, info, reference = found
    assert dp < TOL and dA < matrix_tol("high-order")
    assert reference["lowered"] >= 4
    for key in ("lowered", "lowered_interior", "unfitted"):
        assert info[key] == reference[key], key
