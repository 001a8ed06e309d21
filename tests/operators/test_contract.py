"""The scheme contract (anisph.operators.base) over every scheme: what it declares it can do is
what its assembly does, its options are checked, and no driver reads more of it than the
contract."""

from __future__ import annotations

import ast
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

import anisph
from anisph.core.cloud import jitter, lattice
from anisph.core.sph import Geometry
from anisph.core.tensors import TensorField
from anisph.operators import SCHEME_NAMES, SCHEMES, get_scheme
from anisph.operators.base import Assembly, Capabilities, Reach, Scheme
from anisph.system.box import box_boundary

SRC = Path(anisph.__file__).parent
DRIVERS = ["system/driver.py", "system/assembled.py", "parallel/driver.py", "parallel/reach.py"]
TENSOR = np.array([[1.5, 0.5], [0.5, 1.5]])


def _setting(n: int = 13, amplitude: float = 0.2):
    cloud = jitter(lattice((n, n)), amplitude, seed=3) if amplitude else lattice((n, n))
    return cloud, Geometry(cloud), TensorField.constant(TENSOR)


@pytest.fixture(params=SCHEMES)
def scheme(request) -> Scheme:
    return get_scheme(request.param)


def test_every_name_gives_its_scheme(scheme):
    assert isinstance(scheme, Scheme) and scheme.name in SCHEMES
    assert get_scheme(scheme.name) is scheme
    assert isinstance(scheme.capabilities, Capabilities)
    assert "auto" in SCHEME_NAMES and set(SCHEMES) < set(SCHEME_NAMES)


def test_options_are_a_frozen_dataclass_checked_by_name(scheme):
    assert dataclasses.is_dataclass(scheme.Options)
    options = scheme.options()
    assert isinstance(options, scheme.Options)
    assert scheme.options(options) is options
    assert scheme.option_names() == tuple(f.name for f in dataclasses.fields(scheme.Options))
    with pytest.raises(ValueError, match=f"scheme '{scheme.name}' has no option 'bogus'"):
        scheme.options({"bogus": 1})
    with pytest.raises(TypeError, match="mapping"):
        scheme.options(3)
    if scheme.option_names():
        name = scheme.option_names()[0]
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(options, name, getattr(options, name))


def test_the_assembly_is_what_the_capabilities_say(scheme):
    # A lattice: brookshaw is consistent only there.
    cloud, geometry, mobility = _setting(21, amplitude=0.0)
    n, d = cloud.n, cloud.dim
    built = scheme.assemble(geometry, mobility, scheme.options())
    assert isinstance(built, Assembly) and built.assembled
    L = built.matrix
    assert sp.issparse(L) and L.shape == (n, n)
    json.dumps(built.diagnostics)
    # Every scheme's interior rows are exact for linear p with a constant tensor on a lattice.
    p = cloud.points @ np.array([0.7, -0.4]) + 0.3
    # Rows whose support the box does not truncate (brookshaw is first order next to it).
    x = cloud.points
    rows = (np.minimum(x, 1.0 - x) > geometry.pairs.radius + 1e-9).all(axis=1)
    if scheme.name == "mfdm":
        rows = rows & (np.diff(L.indptr) > 0)
    assert np.abs(L @ p)[rows].max() <= 1e-8 * np.abs(L).max()
    assert built.boundary_rhs is None, "no boundary given, no data terms"
    alone = scheme.assemble(geometry, mobility, scheme.options(), matrix_only=True)
    assert (alone.matrix != L).nnz == 0, "matrix_only leaves the operator as it is"
    volumes = cloud.volumes if built.volumes is None else built.volumes
    assert volumes.shape == (n,) and (volumes > 0).all()
    caps = scheme.capabilities
    assert (built.pair_flux is not None) == caps.own_pair_flux
    if caps.own_pair_flux:
        assert built.pair_flux.shape == (n * d, n)
    if caps.symmetric_with_volumes:
        VL = volumes[:, None] * L.toarray()
        np.testing.assert_allclose(VL, VL.T, atol=1e-11 * np.abs(VL).max())
    if caps.matrix_free:
        unassembled = scheme.operator(geometry, mobility, scheme.options())
        x = np.linspace(0.0, 1.0, n)
        np.testing.assert_allclose(unassembled.operator @ x, L @ x, rtol=1e-10, atol=1e-10)
    else:
        with pytest.raises(ValueError, match="no matrix-free form"):
            scheme.operator(geometry, mobility, scheme.options())


def test_boundary_points_are_taken_only_by_the_schemes_that_say_so(scheme):
    if not scheme.capabilities.boundary_points:
        pytest.skip("the scheme takes no boundary points")
    cloud, geometry, mobility = _setting()
    problem = anisph.Problem(cloud, TENSOR, 0.0, lambda x: x[:, 0] + 2 * x[:, 1])
    built = scheme.assemble(geometry, mobility, scheme.options(), boundary=box_boundary(problem))
    assert built.boundary_rhs is not None and built.boundary_rhs.shape == (cloud.n,)
    with pytest.raises(TypeError, match="BoxBoundary"):
        scheme.assemble(geometry, mobility, scheme.options(), boundary="box")


def test_the_reach_covers_the_kernels_pairs(scheme):
    reach = Reach(pairs=4.0, anisotropy=9.0, positive_radius=6.0, flux="quadratic")
    assert scheme.reach(scheme.options(), reach) >= reach.pairs


def test_the_default_flux_and_rows_are_the_schemes_own(scheme):
    disc = anisph.Discretisation(scheme=scheme.name)
    caps = scheme.capabilities
    assert disc.flux_method == caps.default_flux
    assert disc.rows == (caps.default_neumann_rows or disc.gradient)


def test_no_scheme_module_keeps_module_flags():
    flags = (
        "DEFAULT_FLUX",
        "DEFAULT_NEUMANN_ROWS",
        "BOUNDARY_POINTS",
        "OWN_PAIR_FLUX",
        "KERNEL_PAIRS",
        "SYMMETRIC_WITH_VOLUMES",
    )
    for name in SCHEMES:
        module = type(get_scheme(name)).__module__
        tree = ast.parse((SRC.parent / Path(*module.split("."))).with_suffix(".py").read_text())
        assigned = {
            t.id
            for node in tree.body
            if isinstance(node, ast.Assign)
            for t in node.targets
            if isinstance(t, ast.Name)
        }
        assert not assigned & set(flags), f"{module} still sets {assigned & set(flags)}"


@pytest.mark.parametrize("path", DRIVERS)
def test_no_driver_names_a_scheme(path):
    tree = ast.parse((SRC / path).read_text())
    names = {
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and isinstance(node.value, str)
    }
    assert not names & set(SCHEMES), f"{path} names {names & set(SCHEMES)}"
    modules = {
        alias.name
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
    }
    assert not modules & {"mfdm", "voronoi", "brookshaw", "lukyanov_vuik", "two_step"}
    pops = [
        node
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and isinstance(node.func, ast.Attribute)
        and node.func.attr == "pop"
        and isinstance(node.func.value, ast.Name)
        and node.func.value.id == "info"
    ]
    assert not pops, f"{path} pops arrays out of info"


def test_capabilities_refuse_a_non_positive_default_eta():
    with pytest.raises(ValueError, match="default_eta must be positive"):
        Capabilities(default_eta=0.0)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_the_default_eta_is_the_schemes_own(scheme):
    # solve() without an eta builds the pairs at the scheme's declared h / dx.
    cloud = jitter(lattice((13, 13)), 0.2, seed=0)
    own = get_scheme(scheme).capabilities.default_eta
    assert anisph.Discretisation(scheme=scheme).eta_in_effect == own
    assert anisph.Discretisation(scheme=scheme).geometry(cloud).eta == own


def test_studies_share_one_geometry_per_eta():
    from anisph.system.options import shared_geometries

    cloud = lattice((9, 9))
    discs = [anisph.Discretisation(scheme=s) for s in ("full-moment", "lukyanov-vuik", "mfdm")]
    discs.append(anisph.Discretisation())  # auto without an eta: built at the solve
    geometries = shared_geometries(cloud, discs)
    etas = {get_scheme(s).capabilities.default_eta for s in ("full-moment", "lukyanov-vuik")}
    assert set(geometries) == etas
    assert all(g.eta == eta and g.cloud is cloud for eta, g in geometries.items())
    assert geometries.get(discs[-1].eta_in_effect) is None
