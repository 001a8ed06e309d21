"""The distributed solve is the serial one: for every scheme and every communicator size, the
pressure equals :func:`anisph.solve`'s to 1e-8 relative, on a 2D and a 3D case, a case with
Neumann rows and a heterogeneous one; the gathered matrix equals the serial matrix entry by
entry."""

from __future__ import annotations

import warnings
from functools import cache

import numpy as np
import pytest

import anisph
from anisph.core.exceptions import AnisphWarning
from anisph.operators import AUTO, SCHEMES, get_scheme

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


@cache
def problem(name: str) -> anisph.Problem:
    return CASES[name]()


@cache
def serial(name: str, scheme: str) -> anisph.Solution:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AnisphWarning)
        return anisph.solve(problem(name), scheme=scheme, tol=1e-12)


LINEAR = tuple(name for name in SCHEMES if not get_scheme(name).capabilities.nonlinear)
"""The schemes the parallel backend runs (a nonlinear one is refused)."""


def test_a_nonlinear_scheme_is_refused():
    comm = split(1)
    if comm is None:
        return
    with pytest.raises(ValueError, match="nonlinear"):
        anisph.parallel.solve(problem("2d"), scheme="ntpfa", comm=comm)
    comm.Free()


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
    """(max |p - p_serial| / max |p_serial|, the same for the matrix, the solve's info) on the
    world's first ``size`` ranks; None on the others."""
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
        result = (dp / np.abs(reference.pressure).max(), dA, db)
    result = comm.bcast(result, root=0)
    comm.Free()
    return (*result, solution.info)


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("scheme", ["brookshaw", "lukyanov-vuik"])
def test_pressure_and_matrix_equal_the_serial_ones(scheme, size):
    found = agreement("2d", scheme, size)
    if found is None:
        return
    dp, dA, db, info = found
    assert dp < TOL
    assert dA < 1e-12 and db < 1e-12
    assert info["ranks"] == size and sum(info["owned"]) == problem("2d").cloud.n


@pytest.mark.slow
@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("scheme", [*LINEAR, AUTO])
def test_every_scheme_and_case_equals_serial(scheme, case, size):
    found = agreement(case, scheme, size)
    if found is None:
        return
    dp, dA, db, info = found
    assert dp < TOL, f"{scheme} on {case}, {size} ranks: pressure off by {dp:.2g}"
    assert dA < 1e-12, f"{scheme} on {case}, {size} ranks: matrix off by {dA:.2g}"
    assert db < 1e-12
    if scheme == AUTO:
        assert info["scheme"] == serial(case, AUTO).info["scheme"]


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("scheme", ["voronoi", "mfdm"])
@pytest.mark.parametrize("case", ["disc", "tangents"])
def test_a_domain_travels_with_the_parts(case, scheme, size):
    found = agreement(case, scheme, size)
    if found is None:
        return
    dp, dA, db, _ = found
    assert dp < TOL and dA < 1e-12 and db < 1e-12


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("scheme", ["full-moment", "lukyanov-vuik"])
def test_variable_smoothing_equals_serial(scheme, size):
    found = agreement("graded", scheme, size)
    if found is None:
        return
    dp, dA, db, info = found
    assert info["smoothing"] == "variable" == serial("graded", scheme).info["smoothing"]
    assert dp < TOL and dA < 1e-12 and db < 1e-12


@pytest.mark.parametrize("size", SIZES)
def test_mfdm_halo_follows_the_anisotropy(size):
    found = agreement("strong", "mfdm", size)
    if found is None:
        return
    dp, dA, _, _ = found
    assert dp < TOL and dA < 1e-12


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize(("case", "scheme"), [("2d", "full-moment"), ("layered", "voronoi")])
def test_amg_solves_agree_with_the_direct_serial_solve(case, scheme, size):
    found = agreement(case, scheme, size, solver="amg")
    if found is None:
        return
    dp, _, _, info = found
    assert dp < TOL
    assert info["ksp_type"] == ("cg" if scheme == "voronoi" else "gmres")
    assert info["iterations"] > 1
    assert info["residual"] <= max(1e-12, info["residual_floor"])
