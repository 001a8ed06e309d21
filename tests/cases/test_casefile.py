"""TOML case files: every kind of cloud, mobility and data value, and the validation of keys,
types and expressions."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

import anisph
from anisph.cases import get_case
from anisph.cases.casefile import load_case

BASE = """
[cloud]
generator = "lattice"
shape = [9, 9]

[mobility]
value = 1.0

[boundary]
dirichlet = 0.0
"""


def _case(tmp_path, text: str, name: str = "case.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_expressions_become_problem_data(tmp_path):
    path = _case(
        tmp_path,
        """
        name = "expr"
        description = "all data as expressions"
        [cloud]
        generator = "jitter"
        shape = [11, 9]
        lower = [0.0, -1.0]
        upper = [2.0, 1.0]
        amplitude = 0.2
        seed = 4
        [mobility]
        tensor = [[2.0, 0.5], [0.5, 1.0]]
        [source]
        value = "sin(pi*x) + y**2"
        [boundary]
        dirichlet = "exp(-x) * cos(y)"
        [exact]
        pressure = "x*y"
        flux = ["-y", "-x"]
        [scheme]
        name = "full-moment"
        eta = 1.5
        kernel = "wendland"
        flux = "sph"
        [solver]
        name = "direct"
        tol = 1e-9
        maxiter = 50
        krylov = "bicgstab"
    """,
    )
    case = load_case(path)
    assert case.name == "expr" and case.description == "all data as expressions"
    cloud = case.problem.cloud
    expected_cloud = anisph.jitter(
        anisph.lattice((11, 9), lower=(0, -1), upper=(2, 1)), 0.2, seed=4
    )
    np.testing.assert_array_equal(cloud.points, expected_cloud.points)
    x, y = cloud.points.T
    problem = case.problem
    np.testing.assert_allclose(problem.source_values, np.sin(math.pi * x) + y**2, rtol=1e-15)
    b = problem.dirichlet_mask
    np.testing.assert_array_equal(b, cloud.boundary)
    np.testing.assert_allclose(problem.dirichlet_values, np.exp(-x[b]) * np.cos(y[b]), rtol=1e-15)
    np.testing.assert_array_equal(problem.mobility_values[0], [[2.0, 0.5], [0.5, 1.0]])
    np.testing.assert_allclose(problem.exact_pressure(cloud.points), x * y, rtol=1e-15)
    np.testing.assert_allclose(
        problem.exact_flux(cloud.points), np.stack([-y, -x], axis=1), rtol=1e-15
    )
    assert case.discretisation == anisph.Discretisation(
        scheme="full-moment", eta=1.5, kernel="wendland", flux="sph", gradient="quadratic"
    )
    assert case.solver_options == anisph.SolverOptions(
        solver="direct", tol=1e-9, maxiter=50, krylov="bicgstab"
    )
    assert "jitter" in case.cloud_source and "amplitude=0.2" in case.cloud_source


def test_a_case_supplies_every_default(tmp_path):
    path = _case(
        tmp_path,
        """
        [case]
        name = "seed"
        tensor = "D"
        solution = "p2"
        [cloud]
        generator = "smooth_map"
        shape = [13, 13]
        amplitude = 0.05
    """,
    )
    problem = load_case(path).problem
    cloud = problem.cloud
    reference = get_case("seed", tensor="D", solution="p2").problem(cloud)
    np.testing.assert_array_equal(problem.source_values, reference.source_values)
    np.testing.assert_array_equal(problem.dirichlet_values, reference.dirichlet_values)
    np.testing.assert_array_equal(problem.mobility_values, reference.mobility_values)
    np.testing.assert_array_equal(
        problem.exact_pressure(cloud.points), reference.exact_pressure(cloud.points)
    )
    np.testing.assert_array_equal(
        problem.exact_flux(cloud.points), reference.exact_flux(cloud.points)
    )
    # The short form, and a table replacing one default: a constant source instead of the case's.
    short = _case(
        tmp_path,
        'case = "fvca5-1.1"\n[cloud]\ngenerator = "lattice"\nshape = [7, 7]\n[source]\nvalue = '
        "2.5\n",
        "short.toml",
    )
    p = load_case(short).problem
    np.testing.assert_array_equal(p.source_values, 2.5)
    np.testing.assert_array_equal(p.mobility_values[0], [[1.5, 0.5], [0.5, 1.5]])


def test_case_references_as_values(tmp_path):
    path = _case(
        tmp_path,
        """
        [cloud]
        generator = "lattice"
        shape = [9, 9]
        [mobility]
        value = { case = "seed", tensor = "N" }
        [source]
        value = { case = "seed", tensor = "N" }
        [boundary]
        dirichlet = { case = "seed", tensor = "N" }
        neumann = { case = "seed", tensor = "N" }
        neumann_on = "x > 1 - 1e-9"
        dirichlet_on = "x < 1 - 1e-9"
        [exact]
        pressure = { case = "seed" }
        flux = { case = "seed", tensor = "N" }
    """,
    )
    problem = load_case(path).problem
    cloud = problem.cloud
    seed = get_case("seed", tensor="N")
    np.testing.assert_array_equal(problem.source_values, seed.source(cloud.points))
    right = cloud.boundary & (cloud.points[:, 0] > 1 - 1e-9)
    np.testing.assert_array_equal(problem.neumann_mask, right)
    expected_q = np.einsum("nd,nd->n", seed.flux(cloud.points[right]), cloud.normals[right])
    np.testing.assert_allclose(problem.neumann_values, expected_q, rtol=1e-15)
    np.testing.assert_array_equal(problem.dirichlet_mask, cloud.boundary & ~right)


def test_neumann_expressions_see_the_normals(tmp_path):
    path = _case(
        tmp_path,
        """
        [cloud]
        generator = "lattice"
        shape = [6, 6]
        [mobility]
        value = 1.0
        [boundary]
        dirichlet = 1.0
        dirichlet_on = "y < 1e-9"
        neumann = "2*nx + 3*ny"
        neumann_on = "y > 1e-9"
    """,
    )
    problem = load_case(path).problem
    normals = problem.cloud.normals[problem.neumann_mask]
    np.testing.assert_array_equal(problem.neumann_values, 2 * normals[:, 0] + 3 * normals[:, 1])


def test_mobility_layers_later_boxes_win(tmp_path):
    path = _case(
        tmp_path,
        """
        [cloud]
        generator = "lattice"
        shape = [11, 11]
        [mobility]
        value = 1.0
        [[mobility.layers]]
        lower = [0.0, 0.3]
        upper = [1.0, 0.5]
        value = 0.01
        [[mobility.layers]]
        lower = [0.4, 0.0]
        upper = [0.6, 1.0]
        angle = 90.0
        eigenvalues = [4.0, 2.0]
        [[mobility.layers]]
        lower = [0.0, 0.85]
        upper = [1.0, 1.0]
        tensor = [["1 + x", "0"], ["0", 2]]
        [boundary]
        dirichlet = 0.0
    """,
    )
    problem = load_case(path).problem
    pts = problem.cloud.points
    M = problem.mobility_values
    for (x, y), m in zip(pts, M):
        if y >= 0.85 - 1e-12:
            expected = [[1 + x, 0], [0, 2]]
        elif 0.4 - 1e-12 <= x <= 0.6 + 1e-12:
            expected = [[2.0, 0.0], [0.0, 4.0]]  # eigenvector of 4 along (cos 90°, sin 90°) = y
        elif 0.3 - 1e-12 <= y <= 0.5 + 1e-12:
            expected = [[0.01, 0], [0, 0.01]]
        else:
            expected = [[1, 0], [0, 1]]
        np.testing.assert_allclose(m, expected, rtol=1e-12, atol=1e-12, err_msg=f"at {(x, y)}")


def test_mobility_from_a_cloud_file_field(tmp_path):
    lat = anisph.lattice((6, 6))
    perm = 1.0 + lat.points[:, 0] ** 2
    rows = ["x,y,boundary,perm,K_xx,K_xy,K_yx,K_yy"]
    for (x, y), b, k in zip(lat.points, lat.boundary, perm):
        rows.append(f"{float(x)!r},{float(y)!r},{int(b)},{float(k)!r},{float(k)!r},0.1,0.1,2")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "points.csv").write_text("\n".join(rows) + "\n")
    text = """
        [cloud]
        file = "data/points.csv"
        [mobility]
        field = "{field}"
        [boundary]
        dirichlet = "x"
    """
    scalar = load_case(_case(tmp_path, text.format(field="perm"), "a.toml")).problem
    np.testing.assert_allclose(scalar.mobility_values[:, 0, 0], perm, rtol=1e-15)
    np.testing.assert_array_equal(scalar.mobility_values[:, 0, 1], 0.0)
    tensor = load_case(_case(tmp_path, text.format(field="K"), "b.toml")).problem
    np.testing.assert_allclose(tensor.mobility_values[:, 0, 0], perm, rtol=1e-15)
    np.testing.assert_array_equal(tensor.mobility_values[:, 0, 1], 0.1)
    with pytest.raises(
        ValueError, match=r"\[mobility\] field: the cloud has no field 'nope'; its fields: perm, K"
    ):
        load_case(_case(tmp_path, text.format(field="nope"), "c.toml"))


def test_mesh_and_written_solution_as_clouds(tmp_path):
    mesh = _case(
        tmp_path,
        """
        [cloud]
        fvca5 = "mesh2_1"
        boundary_volumes = "shepard"
        [mobility]
        value = 1.0
        [boundary]
        dirichlet = 0.0
    """,
        "mesh.toml",
    )
    cloud = load_case(mesh).problem.cloud
    assert cloud.n == 32
    np.testing.assert_array_equal(cloud.volumes[:16], 1.0 / 16)
    # A solution written to VTU reads back as a cloud whose mobility field feeds the next case.
    first = load_case(
        _case(
            tmp_path, BASE.replace("value = 1.0", "tensor = [[2.0, 0.3], [0.3, 1.0]]"), "first.toml"
        )
    )
    anisph.write(first.solve(), tmp_path / "first.vtu")
    second = load_case(
        _case(
            tmp_path,
            """
        [cloud]
        file = "first.vtu"
        volumes = "shepard"
        [mobility]
        field = "mobility"
        [boundary]
        dirichlet = "y"
    """,
            "second.toml",
        )
    )
    np.testing.assert_array_equal(second.problem.mobility_values, first.problem.mobility_values)
    np.testing.assert_array_equal(second.problem.cloud.points, first.problem.cloud.points)
    assert second.problem.cloud.volume_method.startswith("shepard")


def test_scheme_options_are_checked_and_passed(tmp_path):
    text = BASE + '\n[scheme]\nname = "brookshaw"\noptions = { mean = "arithmetic" }\n'
    case = load_case(_case(tmp_path, text))
    assert case.discretisation.options == {"mean": "arithmetic"}
    assert case.solve().info["mean"] == "arithmetic"
    with pytest.raises(
        ValueError,
        match=r"\[scheme.options\]: scheme 'brookshaw' has no option 'average'; its options: mean",
    ):
        load_case(_case(tmp_path, text.replace("mean =", "average ="), "b.toml"))
    with pytest.raises(ValueError, match=r"'eta' is not a scheme option"):
        load_case(_case(tmp_path, text.replace('mean = "arithmetic"', "eta = 2.0"), "c.toml"))


def test_scheme_auto_is_accepted_and_chosen_at_the_solve(tmp_path):
    case = load_case(_case(tmp_path, BASE + '\n[scheme]\nname = "auto"\neta = 1.5\n'))
    assert case.discretisation == anisph.Discretisation(scheme="auto", eta=1.5)
    solution = case.solve()
    chosen = solution.info["auto"]["scheme"]
    assert chosen in anisph.SCHEMES and solution.info["scheme"] == chosen
    named = anisph.solve(case.problem, scheme=chosen, eta=1.5)
    np.testing.assert_array_equal(solution.pressure, named.pressure)
    # Left out, the scheme is the library's default: the same file without the key.
    default = load_case(_case(tmp_path, BASE + "\n[scheme]\neta = 1.5\n", "default.toml"))
    assert default.discretisation.scheme == anisph.Discretisation().scheme


UNSAFE = [
    "__import__('os')",
    "().__class__",
    "open",
    "x.real",
    "lambda: 1",
    "open('/etc/passwd').read()",
]


@pytest.mark.parametrize("expression", UNSAFE)
@pytest.mark.parametrize("where", ["source", "dirichlet", "exact"])
def test_unsafe_expressions_are_rejected(tmp_path, expression, where):
    text = {
        "source": BASE + f"\n[source]\nvalue = '''{expression}'''\n",
        "dirichlet": BASE.replace("dirichlet = 0.0", f"dirichlet = '''{expression}'''"),
        "exact": BASE + f"\n[exact]\npressure = '''{expression}'''\n",
    }[where]
    path = _case(tmp_path, text)
    with pytest.raises(ValueError) as info:
        load_case(path)
    message = str(info.value)
    assert message.startswith(str(path))
    assert {
        "source": "[source] value",
        "dirichlet": "[boundary] dirichlet",
        "exact": "[exact] pressure",
    }[where] in message
    assert "is not allowed" in message


@pytest.mark.parametrize(
    ("text", "error", "message"),
    [
        (
            BASE + "\n[extra]\nx = 1\n",
            ValueError,
            r"unknown key 'extra' in the top level; allowed keys: name,",
        ),
        (
            BASE.replace("shape = [9, 9]", 'shape = [9, 9]\ncolour = "red"'),
            ValueError,
            r"unknown key 'colour' in \[cloud\]",
        ),
        (
            BASE.replace("value = 1.0", "value = 1.0\nviscosity = 2"),
            ValueError,
            r"unknown key 'viscosity' in \[mobility\]",
        ),
        (
            BASE + "\n[[mobility.layers]]\nlower = [0, 0]\nupper = [1, 1]\nvalue = 2\ncolor = 1\n",
            ValueError,
            r"unknown key 'color' in \[\[mobility.layers\]\] 1",
        ),
        (BASE + "\n[solver]\nmethod = 'lu'\n", ValueError, r"unknown key 'method' in \[solver\]"),
        (
            BASE.replace("shape = [9, 9]", 'shape = "9x9"'),
            TypeError,
            r"\[cloud\] shape: must be a list of integers, got a string",
        ),
        (
            BASE.replace("shape = [9, 9]", "shape = [9.0, 9]"),
            TypeError,
            r"\[cloud\] shape: must be a list of integers",
        ),
        (
            BASE + "\n[scheme]\neta = '2'\n",
            TypeError,
            r"\[scheme\] eta: must be a number, got a string",
        ),
        (BASE + "\n[scheme]\neta = -1.0\n", ValueError, r"\[scheme\] eta: must be positive"),
        (
            BASE + "\n[solver]\ntol = true\n",
            TypeError,
            r"\[solver\] tol: must be a number, got a boolean",
        ),
        (BASE + "\n[solver]\nmaxiter = 0\n", ValueError, r"\[solver\] maxiter: must be >= 1"),
        (
            BASE + "\n[solver]\nname = 'lu'\n",
            ValueError,
            r"\[solver\] name: must be one of auto, direct, amg",
        ),
        (
            BASE + "\n[scheme]\nname = 'magic'\n",
            ValueError,
            r"\[scheme\] name: scheme 'magic' is unknown",
        ),
        (
            BASE + "\n[scheme]\nkernel = 'gauss'\n",
            ValueError,
            r"\[scheme\] kernel: must be one of cubic",
        ),
        (
            BASE.replace("value = 1.0", "value = true"),
            TypeError,
            r"\[mobility\] value: must be a number, an expression",
        ),
        (
            BASE.replace("value = 1.0", "value = -1.0"),
            ValueError,
            r"\[mobility\] value: must be positive",
        ),
        (
            BASE.replace("value = 1.0", "value = 1.0\ntensor = [[1, 0], [0, 1]]"),
            ValueError,
            r"\[mobility\]: needs exactly one of",
        ),
        (
            BASE.replace("value = 1.0", "tensor = [[1, 0]]"),
            TypeError,
            r"\[mobility\] tensor: must be a 2 x 2 list of lists",
        ),
        (
            BASE.replace("value = 1.0", "angle = 30.0"),
            ValueError,
            r"\[mobility\]: angle / rotation needs eigenvalues",
        ),
        (
            BASE.replace("value = 1.0", "value = '1 + z'"),
            ValueError,
            r"uses z, but the cloud is 2-dimensional",
        ),
        (BASE.replace("value = 1.0", "value = '1 - 2*x'"), ValueError, r"\[mobility\].*positive"),
        (
            BASE.replace("[cloud]\n", "").replace('generator = "lattice"\nshape = [9, 9]\n', ""),
            ValueError,
            r"the \[cloud\] table is required",
        ),
        (
            BASE.replace('generator = "lattice"', 'generator = "lattice"\nfile = "p.csv"'),
            ValueError,
            r"needs exactly one of generator, file, fvca5",
        ),
        (
            BASE.replace('generator = "lattice"', 'generator = "grid"'),
            ValueError,
            r"\[cloud\] generator: must be one of lattice, jitter",
        ),
        (
            BASE.replace("shape = [9, 9]", "shape = [9, 9]\namplitude = 0.1"),
            ValueError,
            r"amplitude: applies to the jitter and smooth_map",
        ),
        (BASE.replace('"lattice"', '"jitter"'), ValueError, r"generator 'jitter' needs amplitude"),
        (
            BASE.replace('generator = "lattice"\nshape = [9, 9]', 'file = "missing.csv"'),
            FileNotFoundError,
            r"no such file",
        ),
        (
            BASE.replace('generator = "lattice"\nshape = [9, 9]', 'fvca5 = "mesh0"'),
            FileNotFoundError,
            r"no such FVCA5 mesh file",
        ),
        (
            BASE.replace(
                'generator = "lattice"\nshape = [9, 9]', 'fvca5 = "mesh2_1"\nshape = [3, 3]'
            ),
            ValueError,
            r"key 'shape' does not apply to a cloud from 'fvca5'",
        ),
        (
            BASE.replace("[boundary]\ndirichlet = 0.0", ""),
            ValueError,
            r"the \[boundary\] table is required",
        ),
        (
            BASE.replace("dirichlet = 0.0", "dirichlet = 0.0\ndirichlet_on = 'x > 5'"),
            ValueError,
            r"selects no boundary particle",
        ),
        (
            BASE.replace("dirichlet = 0.0", "dirichlet = 0.0\ndirichlet_on = 'x + 1'"),
            ValueError,
            r"must be a condition",
        ),
        (
            BASE.replace("dirichlet = 0.0", "neumann = 'nz'"),
            ValueError,
            r"\[boundary\] neumann: .*name 'nz' is not allowed",
        ),
        (
            BASE + "\n[exact]\nflux = ['x']\n",
            TypeError,
            r"\[exact\] flux: must be a list of 2 numbers or expressions",
        ),
        (
            BASE + "\n[source]\nvalue = { case = 'nope' }\n",
            ValueError,
            r"\[source\] value: case 'nope' is unknown; known cases: seed",
        ),
        (
            BASE + "\n[source]\nvalue = { case = 'seed', tensor = 'Q' }\n",
            ValueError,
            r"tensor 'Q' is unknown for case 'seed'",
        ),
        (
            BASE + "\n[source]\nvalue = { case = 'seed', colour = 1 }\n",
            ValueError,
            r"has no option colour",
        ),
        (
            BASE + "\n[source]\nvalue = { case = 'seed-3d' }\n",
            ValueError,
            r"case 'seed-3d' is 3D, the cloud is 2D",
        ),
        ("case = 3\n" + BASE, TypeError, r"\[case\]: must be a case name or a table"),
        (BASE + "\n[case]\ntensor = 'N'\n", ValueError, r"\[case\]: needs a name"),
        (BASE + "\n[scheme]\noptions = 3\n", TypeError, r"\[scheme\] options: must be a table"),
        ("name = 1\n" + BASE, TypeError, r"toml: name: must be a string, got an integer \(1\)"),
        (BASE + "\n[cloud]\nshape = [3, 3]\n", ValueError, r"invalid TOML"),
        ("[cloud\n", ValueError, r"invalid TOML: .*line 1"),
    ],
)
def test_validation_names_the_key(tmp_path, text, error, message):
    path = _case(tmp_path, text)
    with pytest.raises(error, match=message) as info:
        load_case(path)
    assert str(path) in str(info.value)


def test_missing_case_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such case file"):
        load_case(tmp_path / "none.toml")


# -- reservoir grids -------------------------------------------------------------------------------

DECK = """\
-- 6 x 4 x 2 cells; a low-permeability column at i = 3, and kz a tenth of kx
DIMENS
6 4 2 /
DX
48*10.0 /
DY
48*5.0 /
DZ
48*2.0 /
PERMX
2*100.0 1*0.5 3*50.0
2*100.0 1*0.5 3*50.0
2*100.0 1*0.5 3*50.0
2*100.0 1*0.5 3*50.0
24*20.0
/
COPY
PERMX PERMY /
PERMX PERMZ /
/
MULTIPLY
PERMY 0.5 /
PERMZ 0.1 /
/
"""

GRID_CASE = """
[cloud]
grid = "data/deck.grdecl"
select = { k = 1 }
[boundary]
dirichlet_sides = { "x-" = 1.0, "x+" = 0.0 }
[scheme]
name = "brookshaw"
neumann_rows = "conservative"
flux = "pairs"
"""


def _deck(tmp_path):
    (tmp_path / "data").mkdir(exist_ok=True)
    path = tmp_path / "data" / "deck.grdecl"
    path.write_text(DECK)
    return path


def test_grid_cloud_mobility_sides_and_fluxes(tmp_path):
    deck = _deck(tmp_path)
    case = load_case(_case(tmp_path, GRID_CASE))
    grid = anisph.read_grid(deck).select(k=1)
    assert case.grid is not None and case.grid.shape == grid.shape == (6, 4)
    assert case.dirichlet_sides == ("x-", "x+")
    assert "grid data/deck.grdecl" in case.cloud_source and "k=1" in case.cloud_source
    problem = case.problem
    cloud = problem.cloud
    np.testing.assert_array_equal(cloud.points, grid.cloud().points)
    # No [mobility]: the grid's permeability per particle (its cell's kx, ky).
    np.testing.assert_array_equal(problem.mobility_values, cloud.fields["permeability"])
    np.testing.assert_array_equal(problem.mobility_values, grid.tensors()[cloud.fields["cell"]])
    assert {100.0, 0.5, 50.0} == set(problem.mobility_values[:, 0, 0])
    np.testing.assert_array_equal(
        problem.mobility_values[:, 1, 1], problem.mobility_values[:, 0, 0] / 2
    )
    # Dirichlet: exactly the face particles of x- (p = 1) and x+ (p = 0); Neumann q = 0 elsewhere.
    face = cloud.fields["face"]
    west, east = face == 0, face == 1
    np.testing.assert_array_equal(problem.dirichlet_mask, west | east)
    assert west.sum() == east.sum() == 4
    np.testing.assert_array_equal(problem.dirichlet_values, np.where(west, 1.0, 0.0)[west | east])
    np.testing.assert_array_equal(problem.neumann_mask, (face == 2) | (face == 3))
    np.testing.assert_array_equal(problem.neumann_values, 0.0)
    assert case.discretisation.neumann_rows == "conservative"
    assert case.discretisation.flux == "pairs"
    solution = case.solve()
    assert solution.pressure.min() >= -1e-12 and solution.pressure.max() <= 1 + 1e-12
    fluxes = case.side_fluxes(solution)
    assert list(fluxes) == ["x-", "x+"]
    assert fluxes["x-"] < 0 < fluxes["x+"]
    assert abs(fluxes["x-"] + fluxes["x+"]) <= 1e-10 * fluxes["x+"]


def test_grid_cloud_options(tmp_path):
    deck = _deck(tmp_path)
    text = (
        GRID_CASE.replace(
            "select = { k = 1 }", "select = { i = [2, 5], k = 2 }\njitter = 0.2\nseed = 3"
        )
        .replace("[boundary]", "[mobility]\nvalue = 2.0\n[boundary]\nneumann = 0.5")
        .replace('"x-" = 1.0, "x+" = 0.0', '"y-" = 3.0')
    )
    case = load_case(_case(tmp_path, text))
    grid = anisph.read_grid(deck).select(i=(2, 5), k=2)
    assert case.grid.shape == (4, 4)
    np.testing.assert_array_equal(case.problem.cloud.points, grid.cloud(jitter=0.2, seed=3).points)
    # A [mobility] table stays allowed and wins over the permeability.
    np.testing.assert_array_equal(case.problem.mobility_values[:, 0, 0], 2.0)
    face = case.problem.cloud.fields["face"]
    np.testing.assert_array_equal(case.problem.dirichlet_mask, face == 2)
    np.testing.assert_array_equal(case.problem.dirichlet_values, 3.0)
    np.testing.assert_array_equal(case.problem.neumann_mask, (face >= 0) & (face != 2))
    np.testing.assert_array_equal(case.problem.neumann_values, 0.5)
    # faces: only the Dirichlet sides get face particles, the others none (no Neumann rows).
    only = load_case(
        _case(
            tmp_path,
            GRID_CASE.replace("select = { k = 1 }", 'select = { k = 1 }\nfaces = ["x-", "x+"]'),
            "f.toml",
        )
    ).problem
    assert only.cloud.boundary.sum() == 8 and not only.neumann_mask.any()
    # A 3D grid (no select), and an SPE layout file of a non-default shape and cell size.
    cube = load_case(_case(tmp_path, GRID_CASE.replace("select = { k = 1 }\n", ""), "c.toml"))
    assert cube.problem.cloud.dim == 3 and case.problem.cloud.dim == 2
    assert cube.problem.dirichlet_mask.sum() == 2 * 4 * 2
    values = np.arange(1.0, 1.0 + 3 * 12).reshape(3, 12)
    (tmp_path / "data" / "small.dat").write_text("\n".join(f"{float(v)!r}" for v in values.ravel()))
    spe = load_case(
        _case(
            tmp_path,
            GRID_CASE.replace(
                '"data/deck.grdecl"',
                '"data/small.dat"\nshape = [3, 2, 2]\ncell_size = [1.0, 2.0, 3.0]',
            ).replace("k = 1", "k = 2"),
            "spe.toml",
        )
    )
    assert spe.grid.shape == (3, 2) and spe.grid.cell_size == (1.0, 2.0)
    cells = spe.problem.cloud.fields["cell"]
    np.testing.assert_array_equal(spe.problem.mobility_values[:, 0, 0], values[0, 6:][cells])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            ('grid = "data/deck.grdecl"', 'grid = "data/deck.grdecl"\ngenerator = "lattice"'),
            r"\[cloud\]: needs exactly one of generator, file, fvca5, grid; got generator, grid",
        ),
        (
            ('"x+" = 0.0', '"x+" = 0.0, "w-" = 0.5'),
            r"\[boundary\] dirichlet_sides: 'w-' is not a side of the 2D grid; its sides: "
            r"x-, x\+, y-, y\+",
        ),
        (('"x+" = 0.0', '"z+" = 0.0'), r"dirichlet_sides: 'z\+' is not a side of the 2D grid"),
        (
            ("k = 1", "k = 3"),
            r"\[cloud\] select: k = 3 is outside 1..2",
        ),
        (
            ("k = 1", "k = 1, j = [3, 5]"),
            r"\[cloud\] select: j = \(3, 5\) is outside 1..4",
        ),
        (("k = 1", "k = 1, l = 2"), r"unknown key 'l' in \[cloud\] select"),
        (
            ('grid = "data/deck.grdecl"', 'grid = "data/none.grdecl"'),
            r"\[cloud\] grid: .*none.grdecl: no such file",
        ),
        (
            ('grid = "data/deck.grdecl"', 'grid = "data/bad.grdecl"'),
            r"\[cloud\] grid: .*bad.grdecl: PERMY missing",
        ),
        (
            ("select = { k = 1 }", 'select = { k = 1 }\nfaces = ["y-"]'),
            r"\[boundary\] dirichlet_sides: side 'x-' has no face particles.*\[cloud\] faces",
        ),
        (("select = { k = 1 }", 'select = { k = 1 }\nfaces = ["q+"]'), r"\[cloud\] faces: 'q\+'"),
        (("select = { k = 1 }", "select = { k = 1 }\njitter = 0.7"), r"\[cloud\] jitter: "),
        (
            ("select = { k = 1 }", "select = { k = 1 }\namplitude = 0.1"),
            r"key 'amplitude' does not apply to a cloud from 'grid'",
        ),
        (
            ("[boundary]", "[boundary]\ndirichlet = 0.0"),
            r"\[boundary\]: dirichlet_sides cannot be combined with dirichlet",
        ),
        (
            ("[boundary]", "[boundary]\nneumann_on = 'x > 0'"),
            r"\[boundary\]: dirichlet_sides cannot be combined with neumann_on",
        ),
        (
            ('"x-" = 1.0, "x+" = 0.0', '"x-" = "1"'),
            r"\[boundary\] dirichlet_sides x-: must be a number",
        ),
        (
            ('flux = "pairs"', 'flux = "magic"'),
            r"\[scheme\] flux: must be one of quadratic, sph, pairs",
        ),
        (
            ('flux = "pairs"', 'gradient = "pairs"'),
            r"\[scheme\] gradient: must be one of sph, quadratic, got",
        ),
        (
            ('neumann_rows = "conservative"', 'neumann_rows = "exact"'),
            r"\[scheme\] neumann_rows: must be one of quadratic, sph, positive, conservative",
        ),
    ],
)
def test_grid_case_errors_name_the_file_and_key(tmp_path, change, message):
    _deck(tmp_path)
    (tmp_path / "data" / "bad.grdecl").write_text(DECK.split("COPY")[0])
    path = _case(tmp_path, GRID_CASE.replace(*change))
    with pytest.raises((ValueError, TypeError), match=message) as info:
        load_case(path)
    assert str(info.value).startswith(str(path))


def test_dirichlet_sides_need_a_grid_cloud(tmp_path):
    path = _case(tmp_path, BASE.replace("dirichlet = 0.0", 'dirichlet_sides = { "x-" = 1.0 }'))
    with pytest.raises(
        ValueError, match=r"\[boundary\] dirichlet_sides: needs a cloud from a grid"
    ):
        load_case(path)
