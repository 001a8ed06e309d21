"""``anisph solve CASE.toml -o OUT/``: the example case files, the three output files, JSON,
progress and errors."""

from __future__ import annotations

import csv
import json
import textwrap
import tomllib
from pathlib import Path

import matplotlib.image
import meshio
import numpy as np
import pytest

import anisph
from anisph.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
EXAMPLE_FILES = sorted(EXAMPLES.glob("*.toml"))


def test_the_examples_are_shipped():
    assert {p.name for p in EXAMPLE_FILES} >= {
        "seed_jitter.toml",
        "layered.toml",
        "fvca5_mesh.toml",
        "eclipse_grid.toml",
        "spe10_layer.toml",
        "spe9_deck.toml",
    }
    assert (EXAMPLES / "data" / "small_grid.grdecl").is_file()


def _grid_file(case: Path) -> Path | None:
    """The reservoir grid file a case file's [cloud] reads, or None."""
    grid = tomllib.loads(case.read_text(encoding="utf-8")).get("cloud", {}).get("grid")
    return None if grid is None else case.parent / grid


def _is_deck(case: Path) -> bool:
    table = tomllib.loads(case.read_text(encoding="utf-8")).get("case", {})
    return isinstance(table, dict) and table.get("name") == "deck"


@pytest.fixture(scope="module")
def example_runs(tmp_path_factory):
    """Each example whose data are here solved once, quietly: {stem: (exit code, output
    directory)} (the SPE10 example needs SPE's file beside the repository)."""
    root = tmp_path_factory.mktemp("examples")
    return {
        case.stem: (main(["solve", str(case), "-o", str(root / case.stem), "-q"]), root / case.stem)
        for case in EXAMPLE_FILES
        if _grid_file(case) is None or _grid_file(case).is_file()
    }


@pytest.mark.parametrize("case", EXAMPLE_FILES, ids=lambda p: p.stem)
def test_each_example_runs_and_writes_its_three_files(example_runs, case):
    if case.stem not in example_runs:
        pytest.skip(f"{case.name}: its grid file {_grid_file(case)} is absent")
    code, out = example_runs[case.stem]
    assert code == 0
    files = ["solution.png", "solution.vtu", "summary.json"]
    if _is_deck(case):
        files += ["cells.csv", "cells.vtu", "wells.csv"]
    assert sorted(p.name for p in out.iterdir()) == sorted(files)
    summary = json.loads((out / "summary.json").read_text())
    n = summary["cloud"]["n"]
    mesh = meshio.read(out / "solution.vtu")
    assert mesh.points.shape == (n, 3)
    assert {"pressure", "flux", "mobility", "volume", "boundary", "dirichlet", "neumann"} <= set(
        mesh.point_data
    )
    assert np.isfinite(mesh.point_data["pressure"]).all()
    image = matplotlib.image.imread(out / "solution.png")
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    for key in (
        "case",
        "case_file",
        "cloud",
        "scheme",
        "sizes",
        "solver",
        "timings",
        "pressure",
        "files",
    ):
        assert key in summary
    assert summary["sizes"]["n"] == n and summary["sizes"]["nnz"] > n
    assert summary["solver"]["residual"] < 1e-8
    # What the case file asked for, and that it is what ran.
    if summary["discretisation"]["scheme"] == "auto":
        assert summary["scheme"]["auto"]["scheme"] == summary["scheme"]["scheme"]
    else:
        assert summary["discretisation"]["scheme"] == summary["scheme"]["scheme"]
    # An eta left to the scheme ("auto" before the choice) is None; one in effect is what ran.
    assert summary["discretisation"]["eta"] in (None, summary["scheme"]["eta"])
    assert summary["solver_options"]["tol"] >= summary["solver"]["residual"]
    assert {"assembly", "solve", "load", "write", "plot"} <= set(summary["timings"])
    if "errors" in summary:
        assert {"pressure_error", "flux_error"} <= set(mesh.point_data)
        # Sanity band for the examples' data (a wrong source expression gives e_p of order 1).
        assert summary["errors"]["e_p"] < 0.05
        assert summary["errors"]["e_u"] < 0.1


def test_layered_example_respects_its_boundary_data(example_runs):
    code, out = example_runs["layered"]
    assert code == 0
    mesh = meshio.read(out / "solution.vtu")
    p = mesh.point_data["pressure"]
    x = mesh.points[:, 0]
    np.testing.assert_allclose(p[x < 1e-9], 1.0, atol=1e-12)
    np.testing.assert_allclose(p[x > 1 - 1e-9], 0.0, atol=1e-12)
    # Isotropic background, no sources: the pressure stays within the Dirichlet range (up to the
    # scheme's small overshoot next to the tilted anisotropic layer).
    assert p.min() > -0.05 and p.max() < 1.05
    assert mesh.point_data["neumann"].sum() > 0


def _check_side_fluxes(summary, out):
    """The outward fluxes of the x- and x+ sides: inflow through x-, the same outflow through x+
    (a conservative scheme, no source)."""
    fluxes = summary["side_fluxes"]
    assert list(fluxes) == ["x-", "x+"]
    assert fluxes["x-"] < 0 < fluxes["x+"]
    assert abs(fluxes["x-"] + fluxes["x+"]) <= 1e-8 * fluxes["x+"]
    mesh = meshio.read(out / "solution.vtu")
    assert {"cell", "face", "area", "permeability"} <= set(mesh.point_data)
    p = mesh.point_data["pressure"]
    face = mesh.point_data["face"]
    np.testing.assert_array_equal(p[face == 0], 1.0)
    np.testing.assert_array_equal(p[face == 1], 0.0)
    # brookshaw is monotone for diagonal permeabilities.
    assert p.min() >= -1e-12 and p.max() <= 1 + 1e-12


def test_eclipse_grid_example_reports_balanced_side_fluxes(example_runs):
    code, out = example_runs["eclipse_grid"]
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cloud"]["source"].startswith("grid data/small_grid.grdecl")
    assert summary["cloud"]["n"] == 20 * 10 + 2 * (20 + 10)
    assert summary["cloud"]["dirichlet"] == 20 and summary["cloud"]["neumann"] == 40
    assert summary["discretisation"]["neumann_rows"] == "conservative"
    _check_side_fluxes(summary, out)


def test_spe10_example_runs(spe10_file, example_runs, tmp_path):
    if "spe10_layer" in example_runs:
        code, out = example_runs["spe10_layer"]
    else:
        # The data live elsewhere ($ANISPH_SPE10): the example pointed at them.
        text = (EXAMPLES / "spe10_layer.toml").read_text(encoding="utf-8")
        case = tmp_path / "spe10_layer.toml"
        case.write_text(
            text.replace('"../../shared/data/spe10/spe_perm.dat.gz"', json.dumps(str(spe10_file)))
        )
        out = tmp_path / "out"
        code = main(["solve", str(case), "-o", str(out), "-q"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cloud"]["n"] == 60 * 220 + 2 * (60 + 220)
    assert summary["cloud"]["dirichlet"] == 2 * 220
    _check_side_fluxes(summary, out)


@pytest.mark.filterwarnings("ignore:mfdm:anisph.core.exceptions.AnisphWarning")
def test_side_fluxes_of_a_scheme_without_boundary_rows_are_null(tmp_path):
    # mfdm has no rows of its own at the boundary particles: no reactions, no side fluxes.
    deck = json.dumps(str(EXAMPLES / "data" / "small_grid.grdecl"))
    text = (
        (EXAMPLES / "eclipse_grid.toml")
        .read_text(encoding="utf-8")
        .replace('"data/small_grid.grdecl"', deck)
        .replace('name = "voronoi"', 'name = "mfdm"\nneumann_rows = "positive"\nflux = "quadratic"')
    )
    case = tmp_path / "mfdm.toml"
    case.write_text(text)
    assert main(["solve", str(case), "-o", str(tmp_path / "m"), "-q"]) == 0
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert summary["side_fluxes"] is None


def test_quiet_prints_nothing(tmp_path, capsys):
    case = _write_case(
        tmp_path,
        """
        [cloud]
        generator = "lattice"
        shape = [6, 6]
        [mobility]
        value = 1.0
        [boundary]
        dirichlet = "x"
    """,
    )
    assert main(["solve", str(case), "-o", str(tmp_path / "q"), "-q"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""


def test_json_progress_and_extra_formats(tmp_path, capsys):
    out = tmp_path / "o"
    case = EXAMPLES / "fvca5_mesh.toml"
    assert main(["solve", str(case), "-o", str(out), "--json", "--also", "csv,npz"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary == json.loads((out / "summary.json").read_text())
    assert "solve (" in captured.err and "assembly" in captured.err and "wrote" in captured.err
    assert (out / "solution.csv").is_file() and (out / "solution.npz").is_file()
    assert {"e_p", "e_u", "e_p_max", "e_u_max"} <= set(summary["errors"])


def _write_case(tmp_path, text, name="case.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_one_and_three_dimensional_cases_plot(tmp_path):
    line = _write_case(
        tmp_path,
        """
        [cloud]
        generator = "lattice"
        shape = [21]
        [mobility]
        value = "1 + x"
        [source]
        value = 1.0
        [boundary]
        dirichlet = 0.0
        [exact]
        pressure = "x"
    """,
        "line.toml",
    )
    assert main(["solve", str(line), "-o", str(tmp_path / "line"), "-q"]) == 0
    assert matplotlib.image.imread(tmp_path / "line" / "solution.png").ndim == 3
    cube = _write_case(
        tmp_path,
        """
        case = "seed-3d"
        [cloud]
        generator = "lattice"
        shape = [7, 7, 7]
        [scheme]
        name = "full-moment"
        eta = 1.3
    """,
        "cube.toml",
    )
    assert main(["solve", str(cube), "-o", str(tmp_path / "cube"), "-q"]) == 0
    summary = json.loads((tmp_path / "cube" / "summary.json").read_text())
    assert summary["cloud"]["dim"] == 3 and "errors" in summary
    assert meshio.read(tmp_path / "cube" / "solution.vtu").point_data["mobility"].shape == (343, 9)


def test_bad_case_files_exit_1_and_bad_arguments_2_with_one_line(tmp_path, capsys):
    bad = _write_case(
        tmp_path,
        """
        [cloud]
        generator = "lattice"
        shape = [5, 5]
        [mobility]
        value = 1.0
        [source]
        value = "__import__('os')"
        [boundary]
        dirichlet = 0.0
    """,
    )
    assert main(["solve", str(bad), "-o", str(tmp_path / "x"), "-q"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("anisph solve: error:") and "__import__" in err
    assert not (tmp_path / "x").exists()
    assert main(["solve", str(tmp_path / "missing.toml"), "-q"]) == 2
    assert "no such case file" in capsys.readouterr().err
    assert main(["solve", str(EXAMPLES / "seed_jitter.toml"), "--also", "xlsx", "-q"]) == 2
    assert "--also" in capsys.readouterr().err
    (tmp_path / "file").write_text("")
    assert (
        main(["solve", str(EXAMPLES / "seed_jitter.toml"), "-o", str(tmp_path / "file"), "-q"]) == 2
    )
    assert "not a directory" in capsys.readouterr().err


def test_help_shows_examples(capsys):
    with pytest.raises(SystemExit) as info:
        main(["solve", "--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    assert "examples:" in text and "anisph solve examples/" in text and "-o OUT" in text


def test_deck_example_writes_cells_wells_and_units(example_runs):
    """The SPE9 deck with Peaceman wells: a hexahedron and a CSV row per active cell, a row per
    well, FIELD units, rates that balance (no other source) and the injector's rate the
    reference's (Eclipse's transmissibilities and well indices)."""
    code, out = example_runs["spe9_deck"]
    assert code == 0
    mesh = meshio.read(out / "cells.vtu")
    assert mesh.cells[0].type == "hexahedron" and len(mesh.cells[0].data) == 9000
    pressure = mesh.cell_data["pressure"][0]
    assert 0.0 <= pressure.min() and pressure.max() <= 1.0
    with open(out / "cells.csv", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0][:5] == ["cell", "i", "j", "k", "x"] and len(rows) == 9001
    with open(out / "wells.csv", encoding="utf-8") as f:
        wells = list(csv.DictReader(f))
    assert len(wells) == 26
    summary = json.loads((out / "summary.json").read_text())
    assert summary["units"]["system"] == "FIELD" and summary["units"]["pressure"] == "psi"
    rates = summary["well_rates"]
    assert abs(sum(rates.values())) < 1e-8 * rates["INJE1"]
    reference = anisph.cases.get_case("deck", wells="peaceman").reference()
    assert rates["INJE1"] == pytest.approx(reference.well_rates["INJE1"], rel=1e-8)


def test_a_2d_summary_says_its_rates_are_per_unit_thickness(example_runs):
    code, out = example_runs["layered"]
    assert code == 0
    units = json.loads((out / "summary.json").read_text())["units"]
    assert units["rate"] == "mobility x pressure (per unit thickness)"
    assert "no unit system" in units["note"]
