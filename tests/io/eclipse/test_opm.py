"""read_opm, the deck as OPM reads it: the handmade fault deck (inactive cell, NTG, MULTX, MULTFLT,
wells), MINPV and zero pore volumes, SPE9 on corner points and on DX/DY/DZ/TOPS, the
transmissibilities and well factors against OPM's own (its simulator's INIT file), the errors."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

REQUIRE = os.environ.get("ANISPH_REQUIRE_OPM") == "1"
"""Set by .ci/run: OPM missing is then a failure, not a skip."""

if REQUIRE:
    import opm  # noqa: F401
else:
    pytest.importorskip("opm")

from anisph.cases.deck import DECKS  # noqa: E402
from anisph.io.cornerpoint.transmissibility import transmissibilities  # noqa: E402
from anisph.io.cornerpoint.wells import peaceman_index  # noqa: E402
from anisph.io.eclipse import opm as opm_reader  # noqa: E402
from anisph.io.eclipse.opm import read_opm  # noqa: E402

DATA = Path(__file__).parent / "data"
FAULT = DATA / "FAULT.DATA"
SPE9 = DECKS["spe9"].parent

# OPM's Darcy constants, from its SI units: darcy = 1 cP cm^2 / (s atm) = 1e-7 / 101325 m^2,
# ft = 0.3048 m, cP = 1e-3 Pa s, psi = 6894.757293168361 Pa, rb = 0.158987294928 m^3,
# day = 86400 s, bar = 1e5 Pa: 0.00112711610 and 0.00852701664. The record's DARCY (0.001127,
# 0.008527) differs from them by 1.03e-4 (FIELD) and 2.0e-6 (METRIC).
MILLIDARCY = 1e-3 * 1e-7 / 101325.0
OPM_DARCY = {
    "FIELD": MILLIDARCY * 0.3048 / 1e-3 * 6894.757293168361 / 0.158987294928 * 86400.0,
    "METRIC": MILLIDARCY / 1e-3 * 1e5 * 86400.0,
}
# OPM writes its INIT arrays in single precision.
FLOAT32_RTOL = 1e-5


def spe9_deck(name: str) -> Path:
    path = SPE9 / name
    if not path.exists():
        pytest.skip(f"{path} is not here")
    return path


def variant(tmp_path: Path, old: str, new: str, name: str = "VARIANT") -> Path:
    """FAULT.DATA with the first ``old`` replaced by ``new``, written to ``tmp_path``."""
    text = FAULT.read_text()
    assert old in text
    path = tmp_path / f"{name}.DATA"
    path.write_text(text.replace(old, new, 1))
    return path


def gindex(i: int, j: int, k: int, shape=(4, 3, 4)) -> int:
    """Global index of 1-based (i, j, k)."""
    nx, ny, _ = shape
    return (i - 1) + nx * ((j - 1) + ny * (k - 1))


# -- the fault deck (tests/io/eclipse/data/FAULT.DATA) --------------------------------------------


@pytest.fixture(scope="module")
def fault():
    return read_opm(FAULT)


def test_fault_cells_and_properties(fault):
    # The deck: 4 x 3 x 4 cells, ACTNUM 0 at (3, 2, 2) only; PERMX = 50 + 10 (i-1) + 5 (j-1)
    # + 20 (k-1), PERMY = PERMX / 2, PERMZ = PERMX / 10, PORO = 0.2 + 0.01 (k-1), NTG 0.8 in
    # layer 3.
    assert fault.shape == (4, 3, 4) and fault.units == "FIELD" and fault.name == "FAULT"
    assert fault.n_active == 47
    assert np.flatnonzero(~fault.active).tolist() == [gindex(3, 2, 2)]
    i, j, k = (fault.ijk() - 1).T
    permx = 50.0 + 10.0 * i + 5.0 * j + 20.0 * k
    np.testing.assert_allclose(
        fault.permeability, np.stack([permx, permx / 2, permx / 10], 1), rtol=1e-14
    )
    np.testing.assert_allclose(fault.porosity, 0.2 + 0.01 * k, rtol=1e-14)
    np.testing.assert_array_equal(fault.ntg, np.where(k == 2, 0.8, 1.0))
    assert fault.info["geometry"] == "COORD/ZCORN" and fault.info["minpv"] is None


def test_fault_multipliers_and_nncs(fault):
    # MULTX 0.5 on i = 1, 0.3 on (2, 1, k); MULTFLT 0.1 on the X+ faces of i = 2 (the fault).
    c = fault.connections
    ia, ja, ka = fault.ijk()[c.a].T
    kb = fault.ijk()[c.b][:, 2]
    lateral_x = c.direction == 0
    expected = np.ones(c.n)
    expected[lateral_x & (ia == 1)] = 0.5
    expected[lateral_x & (ia == 2)] = 0.1
    expected[lateral_x & (ia == 2) & (ja == 1)] = 0.03
    np.testing.assert_allclose(c.multiplier, expected, rtol=1e-14)
    # The cells of i = 3, 4 are 10 ft deeper than those of i = 1, 2 (half a 20 ft layer at the
    # thinnest): cell (2, j, k + 1) meets (3, j, k) across the fault, for k = 1..3 and j = 1..3,
    # but for (3, 2, 2), which is inactive: 8 NNCs, all on the fault.
    nnc = c.nnc
    assert nnc.sum() == 8
    assert np.all(lateral_x[nnc] & (ia[nnc] == 2) & (ka[nnc] == kb[nnc] + 1))
    assert {(int(j), int(k)) for j, k in zip(ja[nnc], kb[nnc])} == {
        (j, k) for j in (1, 2, 3) for k in (1, 2, 3)
    } - {(2, 2)}


def test_fault_wells(fault):
    # WELSPECS INJ at (1, 1), PROD at (4, 3), reference depth defaulted; COMPDAT k = 1..4, CF and
    # Kh defaulted, diameter 0.5, PROD with skin 1; WCONINJE INJ, WCONPROD PROD.
    assert list(fault.wells) == ["INJ", "PROD"]
    for name, kind, (i, j), skin in (
        ("INJ", "injector", (1, 1), 0.0),
        ("PROD", "producer", (4, 3), 1.0),
    ):
        w = fault.wells[name]
        assert (w.kind, w.head, w.reference_depth) == (kind, (i, j), None)
        np.testing.assert_array_equal(w.ijk, [[i, j, k] for k in range(1, 5)])
        np.testing.assert_array_equal(
            w.cells, np.searchsorted(fault.global_index, [gindex(i, j, k) for k in range(1, 5)])
        )
        assert np.isnan(w.cf).all() and np.isnan(w.kh).all()
        np.testing.assert_array_equal(w.diameter, 0.5)
        np.testing.assert_array_equal(w.skin, skin)
        assert w.direction.tolist() == ["Z"] * 4


def test_wells_of_actions_are_left_out(tmp_path):
    # A well that only an ACTIONX defines exists in OPM's schedule when the action fires.
    action = (
        "ACTIONX\n'A1' 1 /\nFOPR > 1e9 /\n/\nWELSPECS\n'LATE' 'G' 2 2 1* 'OIL' /\n/\n"
        "COMPDAT\n'LATE' 2 2 1 1 'OPEN' 1* 1* 0.5 /\n/\nENDACTIO\n\nTSTEP\n1 /\n"
    )
    grid = read_opm(variant(tmp_path, "TSTEP\n1 /\n", action))
    assert list(grid.wells) == ["INJ", "PROD"]


def test_minpv_deactivates_as_opm_flow_does(tmp_path):
    # OPM's simulator with MINPV 7000 rb deactivates (1, 3, 3) alone (its pore volume is 6186 rb,
    # the smallest; the next is above 7000), measured from its EGRID's ACTNUM.
    grid = read_opm(variant(tmp_path, "\nPROPS", "\nMINPV\n7000.0 /\n\nPROPS"))
    assert grid.info["minpv"] == pytest.approx(7000.0, rel=1e-12)
    assert grid.info["minpv_removed"].tolist() == [gindex(1, 3, 3)]
    assert np.flatnonzero(~grid.active).tolist() == [gindex(3, 2, 2), gindex(1, 3, 3)]
    # MINPVV, per cell, replaces MINPV (OPM's simulator removes nothing with MINPV 7000 and
    # MINPVV 100, and (1, 3, 3) with MINPVV 7000).
    grid = read_opm(variant(tmp_path, "\nPROPS", "\nMINPV\n7000 /\nMINPVV\n48*100 /\n\nPROPS"))
    assert grid.n_active == 47 and grid.info["minpv"].shape == (48,)
    grid = read_opm(variant(tmp_path, "\nPROPS", "\nMINPVV\n48*7000 /\n\nPROPS"))
    assert grid.info["minpv_removed"].tolist() == [gindex(1, 3, 3)]
    # OPM's schedule leaves out a connection in a cell MINPV removes.
    minpvv = " ".join("1e9" if g == gindex(1, 1, 2) else "0" for g in range(48))
    grid = read_opm(variant(tmp_path, "\nPROPS", f"\nMINPVV\n{minpvv} /\n\nPROPS"))
    assert grid.wells["INJ"].ijk[:, 2].tolist() == [1, 3, 4]
    # A threshold below every cell removes none.
    grid = read_opm(variant(tmp_path, "\nPROPS", "\nMINPORV\n100.0 /\n\nPROPS"))
    assert grid.n_active == 47 and grid.info["minpv_removed"].size == 0


def test_actnum_set_by_equals(tmp_path):
    # EQUALS ACTNUM 0 on the box (1, 1, 1): the deck's ACTNUM array does not say it.
    grid = read_opm(variant(tmp_path, "\nPROPS", "\nEQUALS\nACTNUM 0 1 1 1 1 1 1 /\n/\n\nPROPS"))
    assert np.flatnonzero(~grid.active).tolist() == [gindex(1, 1, 1), gindex(3, 2, 2)]


def test_zero_pore_volume_is_inactive(tmp_path):
    # PORO 0 in (1, 1, 1): OPM deactivates cells without pore volume; INJ loses that connection.
    grid = read_opm(variant(tmp_path, "PORO\n0.200", "PORO\n0.000"))
    assert np.flatnonzero(~grid.active).tolist() == [gindex(1, 1, 1), gindex(3, 2, 2)]
    assert grid.wells["INJ"].ijk[:, 2].tolist() == [2, 3, 4]


@pytest.mark.parametrize(
    "section, expected",
    # A second GRID MULTFLT 'F*' 0.5 replaces F1's 0.1: 0.3 * 0.5 and 0.5 on the fault; an EDIT
    # MULTFLT 0.5 multiplies it: 0.3 * 0.1 * 0.5 and 0.05 (OPM's INIT MULTX for both decks).
    [("GRID", {0.15, 0.5}), ("EDIT", {0.015, 0.05})],
)
def test_multflt_replaces_in_grid_and_multiplies_in_edit(tmp_path, section, expected):
    add = "MULTFLT\n'F*' 0.5 /\n/\n\n"
    path = variant(
        tmp_path, "\nPROPS\n", f"\n{'EDIT' + chr(10) if section == 'EDIT' else ''}{add}PROPS\n"
    )
    grid = read_opm(path)
    c = grid.connections
    on_fault = (c.direction == 0) & (grid.ijk()[c.a][:, 0] == 2)
    assert set(np.round(c.multiplier[on_fault], 12).tolist()) == expected


# -- SPE9 -----------------------------------------------------------------------------------------


def permvalues() -> np.ndarray:
    """PERMX of PERMVALUES.DATA, read here with a regular expression (comments, N*value)."""
    text = re.sub(r"--[^\n]*", "", (SPE9 / "PERMVALUES.DATA").read_text())
    body = text.split("PERMX", 1)[1].split("/", 1)[0]
    values = []
    for token in body.split():
        count, _, value = token.rpartition("*")
        values += [float(value)] * (int(count) if count else 1)
    return np.array(values)


def compdat(path: Path) -> dict[str, list[tuple[int, int, int]]]:
    """The COMPDAT cells of a deck, read here with a regular expression."""
    text = re.sub(r"--[^\n]*", "", path.read_text()).split("COMPDAT", 1)[1].split("\n/", 1)[0]
    cells: dict[str, list[tuple[int, int, int]]] = {}
    for name, i, j, k1, k2 in re.findall(r"'(\w+)'\s+(\d+)\s+(\d+)\s+(\d+)\s+(\d+)", text):
        cells.setdefault(name, []).extend((int(i), int(j), k) for k in range(int(k1), int(k2) + 1))
    return cells


@pytest.mark.parametrize(
    "name, geometry", [("SPE9_CP.DATA", "COORD/ZCORN"), ("SPE9.DATA", "DX/DY/DZ/TOPS")]
)
def test_spe9(name, geometry):
    path = spe9_deck(name)
    grid = read_opm(path)
    assert grid.shape == (24, 25, 15) and grid.n_active == 9000 and grid.units == "FIELD"
    assert grid.info["geometry"] == geometry
    permx = permvalues()
    np.testing.assert_allclose(grid.permeability[:, 0], permx, rtol=1e-14)
    np.testing.assert_allclose(grid.permeability[:, 1], permx, rtol=1e-14)
    np.testing.assert_allclose(grid.permeability[:, 2], 0.01 * permx, rtol=1e-14)
    # README: 300 ft x 300 ft cells in plan, layers of 20, 15, ..., 100 ft: 359 ft in all.
    np.testing.assert_allclose(grid.volumes.sum(), 24 * 25 * 300.0 * 300.0 * 359.0, rtol=1e-12)
    wells = compdat(path)
    assert len(grid.wells) == 26 and list(grid.wells) == list(wells)
    for well_name, cells in wells.items():
        w = grid.wells[well_name]
        assert w.kind == ("injector" if well_name == "INJE1" else "producer")
        assert [tuple(c) for c in w.ijk.tolist()] == cells
        np.testing.assert_array_equal(grid.ijk()[w.cells], w.ijk)
    assert [tuple(c) for c in grid.wells["INJE1"].ijk.tolist()] == [
        (24, 25, k) for k in range(11, 16)
    ]


def test_spe9_nncs_of_the_dipping_tops():
    # SPE9.DATA's TOPS step by up to 52.9 ft from one column to the next along I, in layers of
    # 8 to 100 ft: the cells meet those of other layers (OPM lists 14950 NNCs, all along I).
    grid = read_opm(spe9_deck("SPE9.DATA"))
    c = grid.connections
    assert c.nnc.sum() == 14950 and np.all(c.direction[c.nnc] == 0)


# -- against OPM's simulator ----------------------------------------------------------------------

_FLOW_INIT = textwrap.dedent(
    """
    import os, sys
    from opm.simulators import BlackOilSimulator
    sim = BlackOilSimulator(sys.argv[1], args=["--output-dir=" + sys.argv[2]])
    sim.step_init()  # writes the EGRID and INIT files
    sys.stdout.flush()
    os._exit(0)  # step_cleanup() without a step crashes
    """
)


def opm_init(deck: Path, out: Path) -> dict[str, np.ndarray]:
    """The INIT and EGRID arrays OPM's simulator writes for ``deck`` (which has INIT in GRID)."""
    if not REQUIRE:
        pytest.importorskip("opm.simulators")
    from opm.io.ecl import EclFile

    run = subprocess.run(
        [sys.executable, "-c", _FLOW_INIT, str(deck), str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    base = out / deck.stem.upper()
    if run.returncode != 0 or not base.with_suffix(".INIT").exists():
        assert not REQUIRE, f"OPM's simulator wrote no INIT file for {deck.name}: {run.stderr}"
        pytest.skip(f"OPM's simulator wrote no INIT file for {deck.name}: {run.stderr[-500:]}")
    arrays = {}
    for suffix in (".INIT", ".EGRID"):
        f = EclFile(str(base.with_suffix(suffix)))
        for name, _, _ in f.arrays:
            arrays[name] = np.asarray(f[name])
    return arrays


def opm_transmissibilities(grid, init) -> np.ndarray:
    """OPM's transmissibility of each of ``grid``'s connections: TRANX/Y/Z of the minus cell
    (in OPM's active order) for neighbours, TRANNNC for the NNCs; NaN where OPM has none."""
    c = grid.connections
    g = grid.global_index
    ga, gb = g[c.a], g[c.b]
    opm_active = np.flatnonzero(init["ACTNUM"] > 0)
    where = np.full(grid.active.size, -1)
    where[opm_active] = np.arange(opm_active.size)
    out = np.full(c.n, np.nan)
    for direction, name in enumerate(("TRANX", "TRANY", "TRANZ")):
        m = ~c.nnc & (c.direction == direction)
        out[m] = init[name][where[ga[m]]]
    pairs = {}
    if "NNC1" in init:
        pairs = {
            (min(p, q), max(p, q)): t
            for p, q, t in zip(init["NNC1"] - 1, init["NNC2"] - 1, init["TRANNNC"])
        }
    for f in np.flatnonzero(c.nnc):
        out[f] = pairs.get((min(ga[f], gb[f]), max(ga[f], gb[f])), np.nan)
    return out


@pytest.mark.parametrize("deck", ["FAULT", "FAULT_MINPV", "FAULT_METRIC", "SPE9_CP", "SPE9"])
def test_transmissibilities_equal_opm_init(tmp_path, deck):
    # Our connections and Eclipse's formula against the TRANX/TRANY/TRANZ/TRANNNC OPM's
    # simulator writes: the same connections (SPE9's dipping TOPS: 14950 NNCs), equal to float32
    # rounding with OPM's Darcy constant (with DARCY's 0.001127 they differ by 1.03e-4).
    if deck == "SPE9_CP":
        path = spe9_deck("SPE9_CP.DATA")
    elif deck == "SPE9":
        # SPE9.DATA asks for no INIT file: a copy that does, beside its INCLUDEd files.
        text = spe9_deck("SPE9.DATA").read_text()
        for name in ("PERMVALUES.DATA", "TOPSVALUES.DATA"):
            (tmp_path / name).write_text((SPE9 / name).read_text())
        path = tmp_path / "SPE9.DATA"
        path.write_text(re.sub(r"^GRID[ \t]*$", "GRID\nINIT", text, count=1, flags=re.M))
    elif deck == "FAULT_MINPV":
        path = variant(tmp_path, "\nPROPS", "\nMINPV\n7000.0 /\n\nPROPS", name="MINPV")
    elif deck == "FAULT_METRIC":
        path = variant(tmp_path, "\nFIELD\n", "\nMETRIC\n", name="METRIC")
    else:
        path = FAULT
    grid = read_opm(path)
    init = opm_init(path, tmp_path / "out")
    np.testing.assert_array_equal(init["ACTNUM"] > 0, grid.active)
    reference = opm_transmissibilities(grid, init)
    assert not np.isnan(reference).any()
    ours = transmissibilities(grid, darcy=False) * OPM_DARCY[grid.units]
    np.testing.assert_allclose(ours, reference, rtol=FLOAT32_RTOL)
    # No connection of OPM's is missing from ours.
    assert sum(np.count_nonzero(init[n]) for n in ("TRANX", "TRANY", "TRANZ")) == np.count_nonzero(
        ~grid.connections.nnc
    )
    assert init.get("TRANNNC", np.zeros(0)).size == grid.connections.nnc.sum()


@pytest.mark.parametrize("deck", ["FAULT", "FAULT_METRIC", "SPE9_CP"])
def test_peaceman_equals_opm_connection_factors(tmp_path, deck):
    # OPM's Schedule computes the defaulted CF of every connection (in double precision).
    if deck == "SPE9_CP":
        path = spe9_deck("SPE9_CP.DATA")
    elif deck == "FAULT_METRIC":
        path = variant(tmp_path, "\nFIELD\n", "\nMETRIC\n", name="METRIC")
    else:
        path = FAULT
    grid = read_opm(path)
    assert grid.units == ("METRIC" if deck == "FAULT_METRIC" else "FIELD")
    for name, well in grid.wells.items():
        ours = peaceman_index(grid, well, darcy=False) * OPM_DARCY[grid.units]
        np.testing.assert_allclose(ours, grid.info["opm_cf"][name], rtol=1e-10)


# -- errors ---------------------------------------------------------------------------------------


def test_errors_of_the_path(tmp_path):
    with pytest.raises(TypeError, match="path must be a str or path-like"):
        read_opm(3)
    with pytest.raises(ValueError, match="path: no such file"):
        read_opm(tmp_path / "NONE.DATA")
    bad = tmp_path / "BAD.DATA"
    bad.write_text("RUNSPEC\nDIMENS\n2 2 /\nGRID\nPORO\n1 2 3 /\n")
    with pytest.raises(ValueError, match="OPM cannot read the deck"):
        read_opm(bad)


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("\nPROPS", "\nPINCH\n/\n\nPROPS", "keyword PINCH is not supported"),
        (
            "\nPROPS",
            "\nMULTNUM\n48*1 /\nMULTREGT\n1 2 0.5 /\n/\n\nPROPS",
            "keyword MULTREGT is not supported",
        ),
        ("FIELD\n", "LAB\n", "units LAB are not supported"),
    ],
)
def test_unsupported_decks(tmp_path, old, new, message):
    with pytest.raises(ValueError, match=message):
        read_opm(variant(tmp_path, old, new))


MINI = """\
RUNSPEC
DIMENS
2 2 1 /
OIL
WATER
FIELD
GRID
DXV
2*100 /
DYV
2*100 /
DZV
10 /
{depth}
PORO
4*0.2 /
PERMX
4*100 /
{permy}
PERMZ
4*10 /
PROPS
SCHEDULE
END
"""


@pytest.mark.parametrize(
    "depth, permy, message",
    [
        # DEPTHZ: OPM builds the grid, read_opm finds no TOPS to build it from.
        ("DEPTHZ\n9*1000 /", "PERMY\n4*100 /", r"GRID has neither .* \(missing: TOPS\)"),
        ("TOPS\n4*1000 /", "", "the deck gives no PERMY"),
    ],
)
def test_mini_decks_missing_arrays(tmp_path, depth, permy, message):
    path = tmp_path / "MINI.DATA"
    path.write_text(MINI.format(depth=depth, permy=permy))
    with pytest.raises(ValueError, match=message):
        read_opm(path)


def test_geometry_must_match_opm_volumes(monkeypatch):
    original = opm_reader._corners

    def stretched(*args):
        corners, geometry = original(*args)
        return corners * np.array([1.0, 1.0, 1.001]), geometry

    monkeypatch.setattr(opm_reader, "_corners", stretched)
    with pytest.raises(ValueError, match="disagree with OPM's grid"):
        read_opm(FAULT)


def test_all_marker_keywords_taken(tmp_path):
    # A cell without pore volume (PORO 0): OPM's active cells are not the deck's ACTNUM, and the
    # three keywords read_opm could mark the cells with are all the deck's.
    ones = "48*1 /\n\n"
    text = FAULT.read_text().replace("PORO\n0.200", "PORO\n0.000", 1)
    markers = "\nFLUXNUM\n" + ones + "MULTNUM\n" + ones + "OPERNUM\n" + ones + "PROPS"
    path = tmp_path / "MARKERS.DATA"
    path.write_text(text.replace("\nPROPS", markers, 1))
    with pytest.raises(ValueError, match="needs one of them free"):
        read_opm(path)


def test_missing_opm_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "opm.io.parser", None)
    with pytest.raises(ImportError, match=r"install anisph\[eclipse\]"):
        read_opm(FAULT)
