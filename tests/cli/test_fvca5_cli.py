"""``anisph fvca5``: the --json schema, the files (JSON, Markdown, figures), the summary on stdout,
the library's defaults where an option is left out, bad arguments (exit code 2)."""

from __future__ import annotations

import json

import matplotlib.image
import pytest

from anisph.analysis.fvca5 import fvca5_report
from anisph.cli import main

SMALL = ["--schemes", "brookshaw,voronoi", "--sizes", "8,16"]


def _strict(text: str) -> dict:
    def refuse(name: str) -> None:
        raise AssertionError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def run_json(tmp_path_factory):
    out = tmp_path_factory.mktemp("fvca5")
    return out, ["fvca5", "--tests", "1.1,3", *SMALL, "--clouds", "lattice,mesh", "-o", str(out)]


def test_json_on_stdout_and_the_files(run_json, capsys):
    out, argv = run_json
    assert main([*argv, "--json"]) == 0
    captured = capsys.readouterr()
    data = _strict(captured.out)
    assert captured.err  # progress goes to stderr
    assert {"benchmark", "settings", "rows", "rates", "skipped", "files"} <= set(data)
    assert data["settings"]["tests"] == ["1.1", "3"]
    assert data["settings"]["schemes"] == ["brookshaw", "voronoi"]
    assert data["settings"]["sizes"] == [8, 16]
    families = {(r["test"], r["family"]) for r in data["rows"]}
    assert families == {("1.1", "lattice"), ("1.1", "mesh"), ("3", "lattice"), ("3", "mesh")}
    for row in data["rows"]:
        assert row["status"] == "ok"
        assert {"nunkw", "nnmat", "sumflux", "umin", "umax"} <= set(row)
        if row["test"] == "3" and row["scheme"] == "voronoi":
            assert 0.0 <= row["umin"] <= row["umax"] <= 1.0 and row["violations"] == 0
    assert _strict((out / "fvca5.json").read_text())["rows"] == data["rows"]
    md = (out / "fvca5.md").read_text()
    assert "## Test 1.1" in md and "## Test 3" in md and "## Summary" in md
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["fvca5_3_lattice.png", "fvca5_3_mesh.png"]
    assert {str(out / name) for name in pngs} <= set(data["files"])
    for name in pngs:
        path = out / name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        image = matplotlib.image.imread(path)
        assert image.shape[0] > 200 and image.shape[1] > 300 and image[..., :3].std() > 0.05


def test_summary_on_stdout(run_json, capsys):
    out, argv = run_json
    assert main([*argv, "-q"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    lines = captured.out.splitlines()
    assert lines[0] == "| test | cloud | brookshaw | voronoi |"
    assert any(line.startswith("| 1.1 | lattice n=16 |") for line in lines)
    assert any(line.startswith("| 3 | mesh mesh4_1_2 |") for line in lines)
    assert f"wrote {out / 'fvca5.json'}" in captured.out


def test_test_4_has_no_mesh_family(tmp_path, capsys):
    argv = ["fvca5", "--tests", "4", "--schemes", "voronoi", "--clouds", "mesh,lattice"]
    assert main([*argv, "--sizes", "8", "-o", str(tmp_path), "--json", "-q"]) == 0
    data = _strict(capsys.readouterr().out)
    assert {r["family"] for r in data["rows"]} == {"lattice"}
    assert data["skipped"] == [
        {"test": "4", "family": "mesh", "reason": data["skipped"][0]["reason"]}
    ]
    assert "mesh5" in data["skipped"][0]["reason"]


def test_left_out_options_are_the_library_defaults(tmp_path, capsys):
    # Neither eta, kernel, solver, tol, jitter nor seed given: the command must measure what
    # fvca5_report measures with none of them (the jitter family depends on all of them).
    argv = ["fvca5", "--tests", "1.1", "--schemes", "brookshaw", "--clouds", "jitter"]
    assert main([*argv, "--sizes", "8,16", "-o", str(tmp_path), "--json", "-q"]) == 0
    data = _strict(capsys.readouterr().out)
    library = fvca5_report(tests=["1.1"], schemes=["brookshaw"], clouds=["jitter"], sizes=[8, 16])
    expected = _strict(json.dumps(library.to_dict()))
    assert data["settings"] == expected["settings"]

    def numbers(rows):
        return [{k: v for k, v in row.items() if k != "seconds"} for row in rows]

    assert len(data["rows"]) == 2
    assert numbers(data["rows"]) == numbers(expected["rows"])
    assert all(row["status"] == "ok" and row["erl2"] > 0 for row in data["rows"])
    assert data["rates"] == expected["rates"]


def test_help_lists_tests_and_examples(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fvca5", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "--tests" in text and "--schemes" in text and "--clouds" in text
    assert "anisph fvca5 --tests 1.1,3" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--tests", "7"], "--tests: '7' is unknown"),
        (["--tests", "3,3"], "repeated"),
        (["--tests", "3,"], "comma-separated names"),
        (["--schemes", "nope"], "--schemes: 'nope' is unknown"),
        (["--clouds", "grid"], "--clouds: 'grid' is unknown"),
        (["--sizes", "a,b"], "--sizes must be comma-separated integers"),
        (["--sizes", "2,8"], "distinct integers >= 4"),
        (["--jitter", "0.7"], "--jitter must lie in"),
        (["--eta", "-1"], "eta"),
        (["--tol", "2"], "tol must lie in (0, 1)"),
    ],
)
def test_bad_arguments_exit_2(tmp_path, capsys, argv, message):
    assert main(["fvca5", *argv, "-o", str(tmp_path / "x"), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("anisph fvca5: error:") and message in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--kernel", "box"], "kernel 'box' is unknown"),
        (["--solver", "magic"], "solver must be one of"),
    ],
)
def test_names_outside_the_choices_exit_2(tmp_path, capsys, argv, message):
    assert main(["fvca5", *argv, "-o", str(tmp_path / "x"), "-q"]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_out_must_be_a_directory(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("")
    assert main(["fvca5", "--tests", "3", *SMALL, "-o", str(target), "-q"]) == 2
    assert "is not a directory" in capsys.readouterr().err
