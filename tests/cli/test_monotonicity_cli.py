"""``anisph monotonicity``: one case (JSON keys, bounds, certificate, PNG), the sweep, help, bad
arguments."""

from __future__ import annotations

import json

import matplotlib.image
import pytest

import anisph
from anisph import AnisphWarning
from anisph.analysis.monotonicity import analyse_case
from anisph.cases import get_case
from anisph.cli import main

API_KEYS = ("case", "scheme", "umin", "umax", "wrong_sign_fraction", "is_m_matrix")
MORE_KEYS = (
    "violations",
    "n",
    "eta",
    "reason",
    "bouchon",
    "mfdm",
    "particles",
    "overshoot",
    "files",
)


def _strict(text: str) -> dict:
    """Parse JSON refusing NaN and Infinity (not JSON)."""

    def refuse(name: str) -> None:
        raise AssertionError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def _one_case(tmp_path, capsys, case: str, scheme: str, n: int = 16, *extra: str) -> dict:
    code = main(
        [
            "monotonicity",
            "--case",
            case,
            "--scheme",
            scheme,
            "--n",
            str(n),
            "--out",
            str(tmp_path),
            "--json",
            "-q",
            *extra,
        ]
    )
    assert code == 0
    captured = capsys.readouterr()
    return _strict(captured.out)


def _assert_png(path) -> None:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200
    assert image[..., :3].std() > 0.05


def test_brookshaw_fvca5_3_respects_the_bounds_and_is_an_m_matrix(tmp_path, capsys):
    data = _one_case(tmp_path, capsys, "fvca5-3", "brookshaw")
    for key in API_KEYS + MORE_KEYS:
        assert key in data, key
    assert (data["case"], data["scheme"], data["n"], data["eta"]) == (
        "fvca5-3",
        "brookshaw",
        16,
        2.0,
    )
    assert data["particles"] == 17 * 17
    assert 0.0 <= data["umin"] < data["umax"] <= 1.0
    assert data["violations"] == 0 and data["overshoot"] == 0.0
    assert data["is_m_matrix"] is True and data["wrong_sign_fraction"] == 0.0
    assert "weakly chained" in data["reason"]
    assert data["bouchon"] is None and data["mfdm"] is None
    png = tmp_path / "monotonicity_fvca5-3_brookshaw.png"
    assert data["files"] == [str(png)]
    _assert_png(png)


def test_lukyanov_vuik_fvca5_3_reports_wrong_signs_and_the_bouchon_margin(tmp_path, capsys):
    data = _one_case(tmp_path, capsys, "fvca5-3", "lukyanov-vuik")
    assert data["wrong_sign_fraction"] > 0 and data["is_m_matrix"] is False
    assert data["reason"].startswith("not a Z-matrix")
    b = data["bouchon"]
    assert isinstance(b["log10_margin"], float) and b["satisfied"] is (b["log10_margin"] < 0)
    assert data["umin"] <= data["umax"]


def test_mfdm_reports_its_fallback(tmp_path, capsys):
    # At its default radii (from the tensor's lattice stencil, 7.8 dx here) with boundary points,
    # every row of FVCA5 test 3 has a positive consistent stencil.
    data = _one_case(tmp_path, capsys, "fvca5-3", "mfdm", 12)
    m = data["mfdm"]
    assert m["fallback"] == 0 and m["width"] == pytest.approx(61**0.5)
    assert m["boundary_point_rows"] > 0 and m["third_moment_dropped"] > 0
    assert data["is_m_matrix"] is True and data["violations"] == 0
    # Capped below that width, they fall back to NNLS stencils, counted and warned.
    with pytest.warns(AnisphWarning, match="no positive consistent stencil"):
        data = _one_case(tmp_path, capsys, "fvca5-3", "mfdm", 12, "--max-radius", "5")
    m = data["mfdm"]
    assert m["max_radius"] == 5.0 and isinstance(m["fallback"], int)
    assert 0 < m["fallback"] <= m["stencils"]
    assert data["is_m_matrix"] is True  # positive stencils, NNLS fallback included


def test_wells_text_report(tmp_path, capsys):
    code = main(
        [
            "monotonicity",
            "--case",
            "wells",
            "--scheme",
            "schwaiger",
            "--n",
            "16",
            "--out",
            str(tmp_path),
            "-q",
        ]
    )
    assert code == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    for word in (
        "wells, schwaiger",
        "u in [",
        "violation(s)",
        "wrong-sign fraction",
        "M-matrix:",
        "Bouchon",
        "wrote",
    ):
        assert word in captured.out, word
    _assert_png(tmp_path / "monotonicity_wells_schwaiger.png")


def test_options_left_out_give_the_librarys_defaults(tmp_path, capsys):
    assert main(["monotonicity", "--n", "8", "-o", str(tmp_path), "--json", "-q"]) == 0
    data = _strict(capsys.readouterr().out)
    # The library with no options on the same case: anisph.solve, and analyse_case.
    problem = get_case("fvca5-3").problem(anisph.lattice((9, 9)))
    solution = anisph.solve(problem)
    free = ~problem.dirichlet_mask
    assert data["case"] == "fvca5-3"
    # The scheme that ran is reported, not "auto"; the choice comes beside it.
    assert data["scheme"] == solution.info["scheme"] != "auto"
    assert data["auto"] == solution.info["auto"]
    assert data["solver"] == solution.info["solver"]
    assert (data["umin"], data["umax"]) == (
        solution.pressure[free].min(),
        solution.pressure[free].max(),
    )
    assert data["eta"] == solution.info["eta"]
    report = analyse_case("fvca5-3", 8).report
    for key in ("scheme", "auto", "solver", "umin", "umax", "wrong_sign_fraction", "is_m_matrix"):
        assert data[key] == report[key], key
    assert data["files"] == [str(tmp_path / f"monotonicity_fvca5-3_{data['scheme']}.png")]
    # Named explicitly, auto is the same choice; the text report names it.
    assert main(["monotonicity", "--scheme", "auto", "--n", "8", "-o", str(tmp_path), "-q"]) == 0
    text = capsys.readouterr().out
    assert f"fvca5-3, {data['scheme']}: n = 8" in text
    assert f"scheme auto: {data['scheme']} ({data['auto']['reason']})" in text


def test_progress_goes_to_stderr_and_json_alone_to_stdout(tmp_path, capsys):
    assert (
        main(
            ["monotonicity", "--scheme", "brookshaw", "--n", "8", "--out", str(tmp_path), "--json"]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert "certificate" in captured.err
    assert _strict(captured.out)["case"] == "fvca5-3"


def test_tiny_sweep_writes_json_and_heat_maps(tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(
        [
            "monotonicity",
            "--sweep",
            "--schemes",
            "brookshaw,lukyanov-vuik",
            "--ratios",
            "1,100",
            "--angles",
            "0,30",
            "--n",
            "8",
            "--out",
            str(out),
            "--json",
            "-q",
        ]
    )
    assert code == 0
    printed = _strict(capsys.readouterr().out)
    written = _strict((out / "sweep.json").read_text())
    assert written["cells"] == printed["cells"]
    assert written["schemes"] == ["brookshaw", "lukyanov-vuik"] and written["ratios"] == [
        1.0,
        100.0,
    ]
    assert written["angles"] == [0.0, 30.0] and written["n"] == 8
    assert len(written["cells"]) == 8
    for cell in written["cells"]:
        if cell["scheme"] == "brookshaw":
            assert cell["wrong_sign_fraction"] == 0.0 and cell["violations"] == 0
    for scheme in ("brookshaw", "lukyanov-vuik"):
        _assert_png(out / f"sweep_{scheme}.png")


def test_sweep_text_table(tmp_path, capsys):
    code = main(
        [
            "monotonicity",
            "--sweep",
            "--case",
            "wells",
            "--schemes",
            "brookshaw",
            "--ratios",
            "1",
            "--angles",
            "0,45",
            "--n",
            "16",
            "--out",
            str(tmp_path),
            "-q",
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "sweep: wells" in out and "brookshaw" in out and "45 deg" in out


def test_help_has_examples(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["monotonicity", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "examples:" in out and "--sweep" in out and "fvca5-3" in out


@pytest.mark.parametrize(
    "argv, word",
    [
        (["--case", "fvca5-1.1"], "--case 'fvca5-1.1' is unknown"),  # not a maximum-principle case
        (["--scheme", "nope"], "--scheme 'nope' is unknown"),
        (["--n", "2"], "--n must be an integer >= 4"),
        (["--ratios", "1,10"], "--ratios needs --sweep"),
        (["--sweep", "--ratios", "1,x"], "--ratios must be comma-separated numbers"),
        (["--sweep", "--ratios", "0.5,10"], "--ratios must be >= 1"),
        (["--sweep", "--angles", "0,,30"], "--angles must be comma-separated numbers"),
        (["--sweep", "--angles", "0,nan"], "--angles must be finite"),
        (["--sweep", "--schemes", "brookshaw,nope"], "--schemes: 'nope' is unknown"),
        (["--sweep", "--schemes", "brookshaw,"], "--schemes must be comma-separated"),
        (["--sweep", "--scheme", "brookshaw"], "--scheme is for one case"),
        (["--sweep", "--case", "nope"], "--case 'nope' is unknown"),
        (["--dense-check", "--n", "64"], "--dense-check needs at most"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, argv, word):
    assert main(["monotonicity", *argv, "--out", str(tmp_path), "-q"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("anisph monotonicity: error:")
    assert word in lines[0]
    assert captured.out == ""


def test_wells_with_positive_neumann_rows_is_monotone(tmp_path, capsys):
    code = main(
        [
            "monotonicity",
            "--case",
            "wells",
            "--scheme",
            "mfdm",
            "--n",
            "24",
            "--neumann-rows",
            "positive",
            "--out",
            str(tmp_path),
            "--json",
            "-q",
        ]
    )
    assert code == 0
    data = _strict(capsys.readouterr().out)
    assert data["is_m_matrix"] is True and data["violations"] == 0
    assert 0.0 <= data["umin"] and data["umax"] <= 1.0
