"""``anisph run`` and ``anisph converge``: outputs, JSON keys, help, and bad arguments (exit code
2, one line)."""

from __future__ import annotations

import json
import subprocess
import sys

import matplotlib.image
import pytest

import anisph
from anisph.cli import main

API_KEYS = ("case", "tensor", "distribution", "scheme", "levels", "errors", "rates", "C")


@pytest.fixture(scope="module")
def run_output(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "results"
    code = main(["run", "--levels", "8,12", "--out", str(out), "-q"])
    return code, out


def test_run_writes_json_with_six_rows(run_output):
    code, out = run_output
    assert code == 0
    data = json.loads((out / "convergence.json").read_text())
    table = data["table"]
    assert len(table) == 6
    assert {(r["tensor"], r["distribution"]) for r in table} == {
        (t, d) for t in ("D", "N") for d in ("uniform", "weak", "high")
    }
    for row in table:
        for key in ("C_p", "alpha_p", "C_u", "alpha_u"):
            assert isinstance(row[key], float) and row[key] > 0
            assert key in row["talk"]
    assert data["settings"]["levels"] == [8, 12]
    assert data["settings"]["scheme"] == "lukyanov-vuik"
    assert data["settings"]["volumes"] == "voronoi"
    assert len(data["studies"]) == 6
    assert [e["n"] for e in data["studies"][0]["errors"]] == [8, 12]


def test_run_writes_a_valid_png(run_output):
    _, out = run_output
    png = out / "convergence.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = matplotlib.image.imread(png)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 400
    assert image[..., :3].std() > 0.05  # something is drawn


def test_run_prints_the_table_with_the_talks_numbers(tmp_path, capsys):
    assert main(["run", "--levels", "6,8", "--out", str(tmp_path), "-q"]) == 0
    captured = capsys.readouterr()
    assert "talk C_p" in captured.out
    assert (
        "0.348" in captured.out and "1.612" in captured.out
    )  # the talk's D-uniform C_p, N-high alpha_u
    assert captured.out.count("uniform") >= 2 and captured.out.count("high") >= 2
    assert captured.err == ""


def test_run_with_shepard_volumes_says_so_and_changes_only_the_jittered_rows(
    run_output, tmp_path, capsys
):
    _, out = run_output
    cells = json.loads((out / "convergence.json").read_text())
    code = main(["run", "--levels", "8,12", "--volumes", "shepard", "--out", str(tmp_path), "-q"])
    assert code == 0
    assert "volumes shepard" in capsys.readouterr().out
    data = json.loads((tmp_path / "convergence.json").read_text())
    assert data["settings"]["volumes"] == "shepard"
    assert {s["volumes"] for s in data["studies"]} == {"shepard"}
    for ours, theirs in zip(cells["table"], data["table"]):
        same = ours["alpha_p"] == theirs["alpha_p"]
        assert same == (ours["distribution"] == "uniform")


def test_run_progress_goes_to_stderr(tmp_path, capsys):
    assert main(["run", "--levels", "6,8", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert "n=8" in captured.err
    assert "n=8" not in captured.out


def test_converge_json_holds_the_api_keys(capsys):
    code = main(
        [
            "converge",
            "--case",
            "seed",
            "--tensor",
            "N",
            "--distribution",
            "high",
            "--scheme",
            "lukyanov-vuik",
            "--levels",
            "8,12,16",
            "--json",
            "-q",
        ]
    )
    assert code == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    for key in API_KEYS:
        assert key in data
    assert (data["case"], data["tensor"], data["distribution"], data["scheme"]) == (
        "seed",
        "N",
        "high",
        "lukyanov-vuik",
    )
    assert data["levels"] == [8, 12, 16]
    assert [e["n"] for e in data["errors"]] == [8, 12, 16]
    for e in data["errors"]:
        assert {"n", "h", "e_p", "e_u"} <= set(e)
    assert set(data["rates"]) >= {"p", "u"} and set(data["C"]) >= {"p", "u"}
    assert data["rates"]["p"] > 1.0
    assert data["volumes"] == "voronoi"


def test_converge_volumes_option_reaches_the_study(capsys):
    argv = ["converge", "--distribution", "high", "--levels", "6,8", "-q"]
    assert main([*argv, "--volumes", "shepard"]) == 0
    out = capsys.readouterr().out
    assert "volumes shepard" in out
    assert main(argv) == 0
    assert "volumes voronoi" in capsys.readouterr().out


def test_converge_json_stdout_is_only_json_when_progress_is_on(capsys):
    assert main(["converge", "--levels", "6,8", "--json"]) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)
    assert "n=8" in captured.err


def test_converge_table_output(capsys):
    assert (
        main(
            ["converge", "--case", "fvca5-1.1", "--levels", "6,8", "--scheme", "full-moment", "-q"]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "fvca5-1.1" in out and "alpha_p" in out and "support radius" in out


@pytest.mark.parametrize("command", ["run", "converge"])
def test_help_has_examples(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "examples:" in out
    assert f"anisph {command}" in out.split("examples:")[1]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["converge", "--case", "nope", "--levels", "6,8"],
            "--case 'nope' is unknown; known cases: seed",
        ),
        (
            ["converge", "--scheme", "nope", "--levels", "6,8"],
            "--scheme 'nope' is unknown; known schemes: brookshaw",
        ),
        (
            ["converge", "--distribution", "nope", "--levels", "6,8"],
            "distribution 'nope' is unknown",
        ),
        (
            ["converge", "--tensor", "Q", "--levels", "6,8"],
            "tensor 'Q' is unknown for case 'seed'; known: D, N",
        ),
        (
            ["converge", "--case", "fvca5-1.1", "--tensor", "N", "--levels", "6,8"],
            "--tensor is not an option",
        ),
        (["converge", "--levels", "20,x"], "--levels must be comma-separated integers"),
        (["converge", "--levels", "20"], "at least 2 levels"),
        (["converge", "--levels", "20,20"], "distinct"),
        (["run", "--levels", "20,x"], "--levels must be comma-separated integers"),
        (["run", "--levels", "40"], "at least 2 levels"),
        (["run", "--scheme", "nope", "--levels", "6,8"], "--scheme 'nope' is unknown"),
        (["run", "--eta", "-1", "--levels", "6,8"], "eta (h / dx) must be positive"),
        (["converge", "--kernel", "gauss", "--levels", "6,8"], "kernel 'gauss' is unknown"),
        (
            ["converge", "--solver", "lu", "--levels", "6,8"],
            "solver must be one of auto, direct, amg",
        ),
        (["converge", "--tol", "2", "--levels", "6,8"], "tol must lie in (0, 1)"),
        (
            ["converge", "--volumes", "cells", "--levels", "6,8"],
            "--volumes: volumes 'cells' is unknown; known volumes: voronoi, shepard",
        ),
        (["run", "--volumes", "cells", "--levels", "6,8"], "volumes 'cells' is unknown"),
        (
            ["converge", "--case", "wells", "--levels", "6,8"],
            "--case 'wells' has no exact solution",
        ),
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, message, capsys, tmp_path):
    if argv[0] == "run":
        argv = [*argv, "--out", str(tmp_path / "never")]
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"anisph {argv[0]}: error: ")
    assert message in lines[0]
    assert "Traceback" not in captured.err
    assert captured.out == ""
    assert not (tmp_path / "never").exists()


def test_console_script_reports_its_version():
    done = subprocess.run(
        [sys.executable, "-m", "anisph", "--version"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0
    assert done.stdout.strip() == f"anisph {anisph.__version__}"


def test_a_solve_that_misses_its_tolerance_exits_1_with_one_line(capsys):
    assert main(["converge", "--levels", "6,8", "--tol", "1e-17", "-q"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("anisph converge: solver error: ")


def test_data_the_library_refuses_exits_1_with_one_line(capsys):
    # --levels 2,3 is a valid argument, but the inclusion's exact pressure vanishes on a 3 x 3
    # lattice's one interior particle: the library refuses the relative error (exit 1), it is
    # no usage error.
    assert main(["converge", "--levels", "1,2", "-q"]) == 2
    capsys.readouterr()
    assert main(["converge", "--case", "inclusion", "--levels", "2,3", "-q"]) == 1
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert (
        len(lines) == 1
        and lines[0].startswith("anisph converge: error: errors: the exact pressure vanishes")
        and "Traceback" not in captured.err
    )
