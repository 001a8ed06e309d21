"""Every command's defaults are the library's: options that are fields of Discretisation or
SolverOptions stay None unless given (the library resolves them, e.g. a scheme's own flux), and a
command run with its defaults gives the numbers of the library function called with its own."""

from __future__ import annotations

import dataclasses
import json

import pytest

import anisph
from anisph.analysis.convergence import convergence_study, level_cloud, talk_table
from anisph.analysis.irregularity import irregularity_study
from anisph.cases import get_case
from anisph.cli import build_parser, main
from anisph.system.options import Discretisation, SolverOptions

LIBRARY_FIELDS = {f.name for f in dataclasses.fields(Discretisation)} | {
    f.name for f in dataclasses.fields(SolverOptions)
}
# The study's or command's own subject, not a default of the library's dataclasses.
OWN = {"scheme", "options"}

COMMANDS = {
    "run": [],
    "converge": [],
    "solve": ["case.toml"],
    "monotonicity": [],
    "fvca5": [],
    "irregularity": [],
}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_options_of_the_library_fields_are_left_to_the_library(command):
    args = build_parser().parse_args([command, *COMMANDS[command]])
    given = {
        name: getattr(args, name)
        for name in LIBRARY_FIELDS - OWN
        if hasattr(args, name) and getattr(args, name) is not None
    }
    assert given == {}, f"anisph {command} sets library defaults itself: {given}"


@pytest.mark.parametrize("command", list(COMMANDS))
def test_the_output_flag_is_spelled_o_out(command):
    parser = build_parser()
    argv = [command, *COMMANDS[command]]
    if any(a.dest == "out" for a in _subparser(parser, command)._actions):
        args = parser.parse_args([*argv, "-o", "x"])
        assert args.out == "x"
        assert parser.parse_args([*argv, "--out", "y"]).out == "y"
    for action in _subparser(parser, command)._actions:
        assert "--output" not in action.option_strings


def _subparser(parser, command):
    for action in parser._actions:
        choices = getattr(action, "choices", None)
        if isinstance(choices, dict) and command in choices:
            return choices[command]
    raise AssertionError(f"no command {command}")


def test_converge_gives_the_librarys_errors_on_the_layered_case(capsys):
    # voronoi's own flux is its face fluxes: exact on the layered case at every level. The
    # command once forced the quadratic fit on it (e_u 0.1-0.2).
    levels = [20, 40, 80]
    argv = ["converge", "--case", "layered", "--distribution", "high", "--scheme", "voronoi"]
    assert main([*argv, "--levels", "20,40,80", "--json", "-q"]) == 0
    command = json.loads(capsys.readouterr().out)
    library = convergence_study(
        get_case("layered"),
        distribution="high",
        levels=levels,
        discretisation=Discretisation(scheme="voronoi"),
    )
    for mine, theirs in zip(command["errors"], library.errors, strict=True):
        assert mine["e_u"] <= 1e-8 and mine["e_p"] <= 1e-8
        assert mine["e_u"] == pytest.approx(theirs.e_u, rel=1e-6, abs=1e-14)
        assert mine["e_p"] == pytest.approx(theirs.e_p, rel=1e-6, abs=1e-14)


def test_the_library_solve_is_exact_on_the_layered_case():
    case = get_case("layered")
    cloud = level_cloud(case, 20, "high", 0)
    errors = anisph.errors(anisph.solve(case.problem(cloud), scheme="voronoi"))
    assert errors["e_u"] <= 1e-8


def test_run_gives_the_librarys_table(tmp_path, capsys):
    assert main(["run", "--levels", "8,16", "-o", str(tmp_path), "-q"]) == 0
    capsys.readouterr()
    written = json.loads((tmp_path / "convergence.json").read_text())
    table = talk_table(levels=[8, 16])
    rows = written["table"]
    assert len(rows) == len(table.rows)
    for mine, theirs in zip(rows, table.rows, strict=True):
        assert mine["alpha_p"] == pytest.approx(theirs["alpha_p"], rel=1e-9)
        assert mine["C_u"] == pytest.approx(theirs["C_u"], rel=1e-9)


def test_irregularity_gives_the_librarys_errors(tmp_path, capsys):
    argv = ["irregularity", "--schemes", "brookshaw", "--amplitudes", "0,0.1", "--seeds", "0"]
    argv += ["--levels", "8,12,16", "-o", str(tmp_path), "--json", "-q"]
    assert main(argv) == 0
    command = json.loads(capsys.readouterr().out)
    library = irregularity_study(get_case("seed"), ["brookshaw"], [0.0, 0.1], [0], [8, 12, 16])
    assert command["solver"] == library.solver == "direct"
    assert len(command["runs"]) == len(library.runs)
    for mine, theirs in zip(command["runs"], library.runs, strict=True):
        assert mine["e_p"] == pytest.approx(theirs.e_p, rel=1e-9)
        assert mine["e_u"] == pytest.approx(theirs.e_u, rel=1e-9)


def test_solve_with_the_default_scheme_reports_the_one_that_ran(tmp_path, capsys):
    case = tmp_path / "case.toml"
    case.write_text(
        '[case]\nname = "seed"\ntensor = "N"\n\n'
        '[cloud]\ngenerator = "jitter"\nshape = [17, 17]\namplitude = 0.1\nseed = 0\n'
    )
    assert main(["solve", str(case), "-o", str(tmp_path / "out"), "--json", "-q"]) == 0
    summary = json.loads(capsys.readouterr().out)
    cloud = anisph.jitter(anisph.lattice((17, 17)), 0.1, seed=0)
    library = anisph.solve(get_case("seed", tensor="N").problem(cloud))
    assert summary["scheme"]["scheme"] == library.info["scheme"] == "high-order"
    assert summary["scheme"]["auto"] == library.info["auto"]
    assert summary["scheme"]["flux_method"] == library.info["flux_method"]
    assert summary["errors"]["e_p"] == pytest.approx(anisph.errors(library)["e_p"], rel=1e-9)
