"""Discretisation and SolverOptions: validation, merging with keywords, conflicts with a
geometry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import anisph
from anisph.system.options import Discretisation, SolverOptions, merged

CLOUD = anisph.lattice((9, 9))
PROBLEM = anisph.cases.get_case("seed", tensor="N").problem(CLOUD)


def test_defaults_are_those_of_solve():
    disc = Discretisation()
    # scheme "auto" is resolved by solve() from the medium; the flux and the Neumann rows then
    # follow the chosen scheme (test_auto.py).
    assert (disc.scheme, disc.eta, disc.kernel, disc.gradient, disc.flux) == (
        "auto",
        None,
        "cubic",
        "quadratic",
        None,
    )
    assert dict(disc.options) == {}
    # eta likewise: each scheme's own (full-moment's smaller support, the others' 2).
    assert disc.eta_in_effect is None
    assert Discretisation(scheme="full-moment").eta_in_effect == 1.3
    assert Discretisation(scheme="high-order").eta_in_effect == 1.7
    assert Discretisation(scheme="lukyanov-vuik").eta_in_effect == 2.0
    assert Discretisation(scheme="full-moment", eta=1.7).eta_in_effect == 1.7
    solved = anisph.solve(PROBLEM)
    assert (solved.info["scheme"], solved.info["eta"]) == ("high-order", 1.7)
    assert Discretisation(scheme="lukyanov-vuik").flux_method == "quadratic"
    assert Discretisation(scheme="lukyanov-vuik").rows == "quadratic"
    assert Discretisation(scheme="voronoi").flux_method == "pairs"
    assert Discretisation(scheme="voronoi").rows == "conservative"
    # Resolved lazily: a template's scheme changed keeps no flux of the old scheme.
    template = Discretisation(scheme="lukyanov-vuik")
    assert template.flux is None and template.neumann_rows is None
    assert dataclasses.replace(template, scheme="voronoi").flux_method == "pairs"
    assert dataclasses.replace(template, scheme="mfdm").rows == "positive"
    assert Discretisation(scheme="voronoi", flux="quadratic").flux_method == "quadratic"
    assert Discretisation().flux_method is None and Discretisation().rows is None
    solving = SolverOptions()
    assert (solving.solver, solving.tol, solving.maxiter, solving.krylov) == (
        "auto",
        1e-10,
        None,
        "gmres",
    )
    plain = anisph.solve(PROBLEM)
    whole = anisph.solve(PROBLEM, discretisation=disc, solver_options=solving)
    np.testing.assert_array_equal(plain.pressure, whole.pressure)


def test_they_are_frozen_and_their_options_read_only():
    disc = Discretisation(scheme="brookshaw", options={"mean": "arithmetic"})
    with pytest.raises(dataclasses.FrozenInstanceError):
        disc.eta = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        disc.options["mean"] = "harmonic"  # type: ignore[index]
    assert disc.summary() == {
        "scheme": "brookshaw",
        "eta": 2.0,
        "kernel": "cubic",
        "gradient": "quadratic",
        "flux": "quadratic",
        "neumann_rows": "quadratic",  # the rows in effect: the gradient's, none being given
        "smoothing": "auto",
        "options": {"mean": "arithmetic"},
    }


@pytest.mark.parametrize(
    "kwargs, exc, message",
    [
        ({"scheme": "fem"}, ValueError, "scheme 'fem' is unknown"),
        ({"eta": 0.0}, ValueError, "eta .* must be positive"),
        ({"eta": "2"}, TypeError, "eta must be a number"),
        ({"kernel": "gauss"}, ValueError, "kernel 'gauss' is unknown"),
        ({"kernel": 3}, TypeError, "kernel must be a name or a Kernel"),
        ({"gradient": "cubic"}, ValueError, "gradient must be one of sph, quadratic"),
        ({"flux": "exact"}, ValueError, "flux must be one of"),
        ({"neumann_rows": "upwind"}, ValueError, "neumann_rows must be one of"),
        (
            {"scheme": "lukyanov-vuik", "options": {"colour": 1}},
            ValueError,
            "scheme 'lukyanov-vuik' has no option 'colour'; its options: mean, normalised_only",
        ),
        ({"options": [("mean", "x")]}, TypeError, "options must be a mapping"),
    ],
)
def test_discretisation_rejects_bad_fields(kwargs, exc, message):
    with pytest.raises(exc, match=message):
        Discretisation(**kwargs)


@pytest.mark.parametrize(
    "kwargs, exc, message",
    [
        ({"solver": "lu"}, ValueError, "solver must be one of auto, direct, amg"),
        ({"krylov": "cg"}, ValueError, "krylov must be one of"),
        ({"tol": 1.0}, ValueError, r"tol must lie in \(0, 1\)"),
        ({"tol": None}, TypeError, "tol must be a number"),
        ({"maxiter": 0}, ValueError, "maxiter must be a positive integer"),
        ({"matrix_free": "yes"}, TypeError, "matrix_free must be True, False or None"),
        ({"matrix_free": True, "solver": "direct"}, ValueError, "needs an iterative solver"),
        ({"neumann_tol": -1.0}, ValueError, "neumann_tol must be positive"),
    ],
)
def test_solver_options_reject_bad_fields(kwargs, exc, message):
    with pytest.raises(exc, match=message):
        SolverOptions(**kwargs)


def test_keywords_join_the_dataclass_and_contradictions_are_refused():
    disc = Discretisation(scheme="brookshaw", eta=1.5)
    assert merged(Discretisation, disc, "discretisation", scheme="brookshaw", eta=None) is disc
    joined = merged(Discretisation, disc, "discretisation", options={"mean": "arithmetic"})
    assert joined.options == {"mean": "arithmetic"} and joined.eta == 1.5
    with pytest.raises(ValueError, match="eta=2.0 conflicts with discretisation.eta = 1.5"):
        merged(Discretisation, disc, "discretisation", eta=2.0)
    with pytest.raises(
        ValueError, match=r"mean='harmonic' conflicts with discretisation.options\['mean'\]"
    ):
        merged(Discretisation, joined, "discretisation", options={"mean": "harmonic"})
    with pytest.raises(TypeError, match="discretisation must be a Discretisation"):
        merged(Discretisation, SolverOptions(), "discretisation")
    with pytest.raises(ValueError, match="tol=1e-06 conflicts with solver_options.tol = 1e-08"):
        anisph.solve(PROBLEM, tol=1e-6, solver_options=SolverOptions(tol=1e-8))
    with pytest.raises(ValueError, match="scheme='mfdm' conflicts"):
        anisph.solve(PROBLEM, "mfdm", discretisation=disc)


def test_a_geometry_fixes_eta_kernel_and_gradient():
    geometry = anisph.Geometry(CLOUD, eta=1.5, kernel="wendland", gradient="quadratic")
    solution = anisph.solve(PROBLEM, geometry=geometry, flux="sph", scheme="full-moment")
    assert (solution.info["eta"], solution.info["kernel"], solution.info["flux_method"]) == (
        1.5,
        "wendland",
        "sph",
    )
    for kwargs, word in (
        ({"eta": 2.0}, "eta=2.0 conflicts with the geometry"),
        ({"kernel": "cubic"}, "kernel=cubic conflicts with the geometry"),
        ({"gradient": "sph"}, "gradient='sph' conflicts with the geometry"),
        ({"discretisation": Discretisation(eta=2.0)}, "eta=2.0 conflicts with the geometry"),
        # eta left to the scheme: the geometry's; the default kernel is not.
        ({"discretisation": Discretisation()}, "kernel=cubic conflicts with the geometry"),
    ):
        with pytest.raises(ValueError, match=word):
            anisph.solve(PROBLEM, geometry=geometry, **kwargs)
    same = anisph.solve(
        PROBLEM,
        geometry=geometry,
        discretisation=Discretisation.of(geometry, scheme="full-moment", flux="sph"),
    )
    np.testing.assert_array_equal(same.pressure, solution.pressure)


def test_assemble_refuses_what_contradicts_its_geometry():
    geometry = anisph.Geometry(CLOUD, eta=1.5)
    np.testing.assert_array_equal(
        anisph.assemble("brookshaw", geometry, 1.0, eta=1.5).toarray(),
        anisph.assemble("brookshaw", CLOUD, 1.0, eta=1.5).toarray(),
    )
    with pytest.raises(ValueError, match="eta=2.0 conflicts with the geometry"):
        anisph.assemble("brookshaw", geometry, 1.0, eta=2.0)
    with pytest.raises(ValueError, match="kernel='wendland' conflicts"):
        anisph.assemble("brookshaw", geometry, 1.0, kernel="wendland")


def test_wrappers_pass_the_dataclasses_whole():
    from anisph.analysis.convergence import convergence_study

    disc = Discretisation(scheme="full-moment", eta=1.5)
    result = convergence_study(
        "seed", levels=(8, 12), discretisation=disc, solver_options=SolverOptions(solver="direct")
    )
    assert (result.scheme, result.eta) == ("full-moment", 1.5)
    assert {row.solver for row in result.errors} == {"direct"}
    with pytest.raises(ValueError, match="eta=2.0 conflicts"):
        convergence_study("seed", levels=(8, 12), eta=2.0, discretisation=disc)


def test_they_pickle_and_copy():
    import copy
    import pickle

    disc = Discretisation(scheme="mfdm", options={"max_radius": 8.0})
    assert pickle.loads(pickle.dumps(disc)) == disc
    assert copy.deepcopy(disc) == disc and copy.deepcopy(disc).options == {"max_radius": 8.0}
    assert pickle.loads(pickle.dumps(SolverOptions(tol=1e-6))) == SolverOptions(tol=1e-6)
