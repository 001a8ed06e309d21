"""read_deck: each keyword's meaning on tiny hand-written decks (3 x 2 x 2 cells).

Global cell (i, j, k), 1-based, is at position (i - 1) + 3 (j - 1) + 6 (k - 1).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from anisph.core.exceptions import AnisphWarning
from anisph.io.eclipse.deck import DEFAULTS, read_deck

HEAD = "DIMENS\n3 2 2 /\nGRID\n"  # lines 1-3


def _g(i, j, k):
    return (i - 1) + 3 * (j - 1) + 6 * (k - 1)


def _deck(tmp_path, body, name="deck.data"):
    path = tmp_path / name
    path.write_text(body)
    return read_deck(path)


def _raises(tmp_path, body, pattern):
    path = tmp_path / "bad.data"
    path.write_text(body)
    with pytest.raises(ValueError, match=r"bad\.data.*" + pattern):
        read_deck(path)


# -- shape and units ------------------------------------------------------------------------------


def test_shape_units_and_where(tmp_path):
    deck = _deck(tmp_path, "RUNSPEC\nFIELD\nDIMENS\n3 2 2 /\nGRID\nSPECGRID\n3 2 2 1 F /\n")
    assert deck.shape == (3, 2, 2) and deck.n_cells == 12
    assert deck.units == "FIELD"
    assert deck.where["units"].endswith("deck.data: FIELD (line 2)")
    assert deck.where["shape"].endswith("deck.data: SPECGRID (line 6)")
    assert deck.cell(_g(2, 2, 2)) == (2, 2, 2)


def test_metric_is_the_default(tmp_path):
    assert _deck(tmp_path, HEAD).units == "METRIC"


@pytest.mark.parametrize("units", ["LAB", "PVT-M"])
def test_lab_units_refused(tmp_path, units):
    _raises(tmp_path, f"RUNSPEC\n{units}\n" + HEAD, rf"{units} \(line 2\): {units} units are not")


def test_specgrid_disagrees_with_dimens(tmp_path):
    _raises(
        tmp_path,
        HEAD + "SPECGRID\n3 2 3 1 F /\n",
        r"SPECGRID \(line 4\): \(3, 2, 3\) disagrees with .*DIMENS \(line 1\): \(3, 2, 2\)",
    )


def test_specgrid_radial_refused(tmp_path):
    _raises(tmp_path, "SPECGRID\n3 2 2 1 T /\n", r"SPECGRID \(line 1\): radial grids")


def test_no_shape(tmp_path):
    _raises(tmp_path, "GRID\n", r"no DIMENS or SPECGRID")
    _raises(tmp_path, "GRID\nPERMX\n12*1 /\n", r"PERMX \(line 2\): comes before DIMENS")


# -- arrays, BOX ----------------------------------------------------------------------------------


def test_array_inside_a_box_gives_only_the_box(tmp_path):
    body = HEAD + "PERMX\n12*1 /\nBOX\n 2 3 1 2 2 2 /\nPERMX\n10 20 30 40 /\nPORO\n4*0.3 /\n"
    body += "ENDBOX\nNTG\n12*0.9 /\n"
    deck = _deck(tmp_path, body)
    want = np.ones(12)
    # The box, i fastest: (2,1,2), (3,1,2), (2,2,2), (3,2,2).
    want[[_g(2, 1, 2), _g(3, 1, 2), _g(2, 2, 2), _g(3, 2, 2)]] = [10, 20, 30, 40]
    np.testing.assert_array_equal(deck.arrays["PERMX"], want)
    poro = deck.arrays["PORO"]
    assert np.isnan(poro).sum() == 8 and np.all(poro[~np.isnan(poro)] == 0.3)
    assert np.isnan(poro[_g(1, 1, 2)]) and poro[_g(3, 2, 2)] == 0.3
    np.testing.assert_array_equal(deck.arrays["NTG"], 0.9)  # after ENDBOX: the whole grid
    assert deck.where["PERMX"].endswith("PERMX (line 8)")


def test_array_count_in_a_box(tmp_path):
    _raises(
        tmp_path,
        HEAD + "BOX\n 1 1 1 2 1 2 /\nPERMX\n12*1 /\n",
        r"PERMX \(line 6\): found 12 values, expected 4",
    )


@pytest.mark.parametrize(
    ("box", "message"),
    [
        ("0 1 1 1 1 1", r"box I1\.\.I2 = 0\.\.1 is not within 1\.\.3"),
        ("1 1 2 1 1 1", r"box J1\.\.J2 = 2\.\.1 is not within 1\.\.2"),
        ("1 1 1 1 1 3", r"box K1\.\.K2 = 1\.\.3 is not within 1\.\.2"),
        ("1 a 1 1 1 1", r"box item 2 must be an integer, got 'a'"),
        ("1 1 1 1 1 1 1", r"expected at most 6 box items"),
    ],
)
def test_bad_box(tmp_path, box, message):
    _raises(tmp_path, HEAD + f"BOX\n {box} /\n", r"BOX \(line 4\), record on line 5: " + message)


def test_non_finite_value_named_with_its_cell(tmp_path):
    _raises(
        tmp_path,
        HEAD + "PERMX\n11*1 inf /\n",
        r"PERMX \(line 4\): value inf of cell \(i, j, k\) = \(3, 2, 2\): values must be finite",
    )


def test_vectors_and_tops_of_the_top_layer(tmp_path):
    body = HEAD + "DXV\n1 2 3 /\nDYV\n4 5 /\nDZV\n6 7 /\nTOPS\n6*100 /\n"
    deck = _deck(tmp_path, body)
    np.testing.assert_array_equal(deck.arrays["DX"], [1, 2, 3] * 4)
    np.testing.assert_array_equal(deck.arrays["DY"], [4, 4, 4, 5, 5, 5] * 2)
    np.testing.assert_array_equal(deck.arrays["DZ"], [6] * 6 + [7] * 6)
    tops = deck.arrays["TOPS"]
    np.testing.assert_array_equal(tops[:6], 100.0)
    assert np.isnan(tops[6:]).all()


def test_tops_in_a_box_top_layer(tmp_path):
    deck = _deck(tmp_path, HEAD + "BOX\n 2 3 1 1 1 2 /\nTOPS\n 50 60 /\nENDBOX\n")
    tops = deck.arrays["TOPS"]
    assert tops[_g(2, 1, 1)] == 50 and tops[_g(3, 1, 1)] == 60
    assert np.isnan(np.delete(tops, [_g(2, 1, 1), _g(3, 1, 1)])).all()


def test_vector_count(tmp_path):
    _raises(tmp_path, HEAD + "DYV\n1 2 3 /\n", r"DYV \(line 4\): found 3 values, expected 2")


def test_arrays_outside_the_grid_section_refused(tmp_path):
    _raises(
        tmp_path,
        HEAD + "EDIT\nMULTX\n12*1 /\n",
        r"MULTX \(line 5\): MULTX in the EDIT section is not supported",
    )


# -- EQUALS, COPY, MULTIPLY, ADD ------------------------------------------------------------------


def test_equals_with_boxes_and_defaults(tmp_path):
    body = HEAD + (
        "EQUALS\n"
        " 'PERMX' 5 1 1 /\n"  # I1 = I2 = 1, J and K defaulted: the whole ranges
        " PORO 0.3 /\n"  # the whole grid
        " PERMY 7 2* 2 2 /\n"  # I defaulted, J1 = J2 = 2, K defaulted
        "/\n"
        "BOX\n 1 2 1 1 1 2 /\n"
        "EQUALS\n"
        " NTG 0.5 /\n"  # defaulted: the current box
        " MULTZ 0.1 2 2 /\n"  # I1 = I2 = 2; J and K from the box (j = 1, k = 1..2)
        "/\n"
        "ENDBOX\n"
    )
    deck = _deck(tmp_path, body)
    permx = deck.arrays["PERMX"]
    cells = [_g(1, j, k) for j in (1, 2) for k in (1, 2)]
    np.testing.assert_array_equal(permx[cells], 5.0)
    assert np.isnan(np.delete(permx, cells)).all()
    np.testing.assert_array_equal(deck.arrays["PORO"], 0.3)
    permy = deck.arrays["PERMY"]
    cells = [_g(i, 2, k) for i in (1, 2, 3) for k in (1, 2)]
    np.testing.assert_array_equal(permy[cells], 7.0)
    assert np.isnan(np.delete(permy, cells)).all()
    # NTG and MULTZ have defaults (1) outside what EQUALS sets.
    ntg = np.ones(12)
    ntg[[_g(1, 1, 1), _g(2, 1, 1), _g(1, 1, 2), _g(2, 1, 2)]] = 0.5
    np.testing.assert_array_equal(deck.arrays["NTG"], ntg)
    multz = np.ones(12)
    multz[[_g(2, 1, 1), _g(2, 1, 2)]] = 0.1
    np.testing.assert_array_equal(deck.arrays["MULTZ"], multz)
    assert deck.where["MULTZ"].endswith("EQUALS (line 11), record on line 13")


def test_copy_multiply_add_with_boxes(tmp_path):
    body = HEAD + (
        "PERMX\n1 2 3 4 5 6 7 8 9 10 11 12 /\n"
        "COPY\n PERMX PERMY /\n PERMX PERMZ 1 3 2 2 1 2 /\n/\n"
        "MULTIPLY\n PERMY 2 1 1 1 2 1 2 /\n/\n"  # i = 1: doubled
        "ADD\n PERMY 0.5 3 3 /\n/\n"  # i = 3: + 0.5
        "MULTIPLY\n MULTX 0.25 1 1 1 1 1 1 /\n/\n"  # a default (1) times 0.25
    )
    deck = _deck(tmp_path, body)
    np.testing.assert_array_equal(
        deck.arrays["PERMY"], [2, 2, 3.5, 8, 5, 6.5, 14, 8, 9.5, 20, 11, 12.5]
    )
    permz = deck.arrays["PERMZ"]
    np.testing.assert_array_equal(permz[[3, 4, 5, 9, 10, 11]], [4, 5, 6, 10, 11, 12])
    assert np.isnan(permz[[0, 1, 2, 6, 7, 8]]).all()
    np.testing.assert_array_equal(deck.arrays["MULTX"], [0.25] + [1.0] * 11)
    assert DEFAULTS["MULTX"] == 1.0


def test_operation_before_definition(tmp_path):
    _raises(
        tmp_path,
        HEAD + "ADD\n PORO 0.1 /\n/\n",
        r"ADD \(line 4\), record on line 5: PORO is added to before it is defined",
    )
    _raises(
        tmp_path,
        HEAD + "COPY\n PERMX PERMY /\n/\n",
        r"COPY \(line 4\), record on line 5: PERMX is copied before it is defined",
    )


def test_operation_where_partly_defined(tmp_path):
    _raises(
        tmp_path,
        HEAD + "EQUALS\n PERMX 1 1 1 /\n/\nMULTIPLY\n PERMX 2 /\n/\n",
        r"MULTIPLY \(line 7\), record on line 8: PERMX is multiplied where it is not defined: 8 "
        r"cells of the box \(first \(i, j, k\) = \(2, 1, 1\)\)",
    )


def test_operations_on_arrays_not_kept_are_skipped(tmp_path):
    body = HEAD + "EQUALS\n SATNUM 1 /\n/\nCOPY\n PERMX FIPNUM /\n/\nPERMX\n12*1 /\n"
    path = tmp_path / "deck.data"
    path.write_text(body)
    with pytest.warns(
        AnisphWarning,
        match=r"deck\.data: skipped keywords EQUALS SATNUM \(line 5\), COPY PERMX FIPNUM "
        r"\(line 8\)",
    ):
        deck = read_deck(path)
    assert set(deck.arrays) == {"PERMX"}


def test_copy_from_an_array_not_kept(tmp_path):
    _raises(tmp_path, HEAD + "COPY\n SATNUM PERMX /\n/\n", r"PERMX copied from SATNUM, an array")


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ("PERMX", r"expected an array name and a value"),
        ("PERMX abc", r"bad value 'abc'"),
        ("PERMX inf", r"the value must be finite"),
        ("PORV 1", r"pore volumes given directly \(PORV\) are not supported"),
    ],
)
def test_bad_operation_records(tmp_path, record, message):
    _raises(
        tmp_path,
        HEAD + f"EQUALS\n {record} /\n/\n",
        r"EQUALS \(line 4\), record on line 5: " + message,
    )


# -- MINPV, PINCH, MAPAXES, refused keywords, skipped keywords ------------------------------------


def test_minpv_pinch_mapaxes(tmp_path):
    body = HEAD + "MAPAXES\n 0 100 0 0 100 0 /\nMINPV\n 0.25 /\nPINCH\n 0.1 GAP /\n"
    deck = _deck(tmp_path, body)
    assert deck.minpv == 0.25 and deck.where["MINPV"].endswith("MINPV (line 6)")
    assert deck.pinch and deck.where["PINCH"].endswith("PINCH (line 8)")
    np.testing.assert_array_equal(deck.mapaxes, [0, 100, 0, 0, 100, 0])
    assert _deck(tmp_path, HEAD).minpv is None


def test_bad_minpv(tmp_path):
    _raises(tmp_path, HEAD + "MINPV\n -1 /\n", r"MINPV \(line 4\): expected a minimum pore volume")


@pytest.mark.parametrize(
    ("keyword", "message"),
    [
        ("NNC\n 1 1 1 2 1 1 0.5 /\n/\n", r"NNC \(line 4\): explicit non-neighbour connections"),
        ("MULTREGT\n 1 2 0.1 /\n/\n", r"MULTREGT \(line 4\): MULTREGT"),
        ("OPERATE\n PERMX 1 3 1 2 1 2 'MULTX' PERMX 2 /\n/\n", r"OPERATE \(line 4\)"),
        ("CARFIN\n 'L' 1 1 1 1 1 1 2 2 2 /\n", r"CARFIN \(line 4\): local grid refinements"),
    ],
)
def test_refused_keywords(tmp_path, keyword, message):
    _raises(tmp_path, HEAD + keyword, message)


def test_skipped_keywords_warned_once_per_file(tmp_path):
    (tmp_path / "props.inc").write_text("SWOF\n0.1 0 1 0\n0.9 1 0 0 /\n")
    body = "RUNSPEC\nTITLE\n  a title\n" + HEAD + "SATNUM\n12*1 /\nPROPS\nINCLUDE\n props.inc /\n"
    body += "PVTW\n 1 2 3 4 5 /\nSOLUTION\nNOSIM\n"
    path = tmp_path / "deck.data"
    path.write_text(body)
    with pytest.warns(AnisphWarning) as record:
        deck = read_deck(path)
    messages = sorted(str(w.message) for w in record)
    # Only the GRID section's skipped keyword is warned about: the fluid tables of PROPS (also
    # from an include) enter no pressure solve, and are listed in Deck.skipped.
    assert len(messages) == 1
    assert re.search(r"deck\.data: skipped keywords SATNUM \(line 7\)$", messages[0])
    assert any(re.search(r"props\.inc: SWOF \(line 1\)$", s) for s in deck.skipped)
    assert any(re.search(r"deck\.data: PVTW \(line 12\)$", s) for s in deck.skipped)


# -- FAULTS, MULTFLT ------------------------------------------------------------------------------


def test_faults_and_multflt(tmp_path):
    body = HEAD + (
        "FAULTS\n"
        " 'F1' 2 2 1 2 1 2 'X' /\n"
        " 'F1' 1 3 1 1 2 2 'J-' /\n"
        " F2 1 1 1 1 1 1 I /\n"
        "/\n"
        "MULTFLT\n 'F1' 0.5 /\n 'F*' 0.2 /\n/\n"
        "EDIT\n"
        "MULTFLT\n F2 3 /\n/\n"
    )
    deck = _deck(tmp_path, body)
    assert deck.faults == {
        "F1": [(2, 2, 1, 2, 1, 2, "X"), (1, 3, 1, 1, 2, 2, "Y-")],
        "F2": [(1, 1, 1, 1, 1, 1, "X")],
    }
    # In GRID a MULTFLT sets the factor (F1: 0.5, then 0.2 from 'F*'); in EDIT it multiplies.
    assert deck.multflt["F1"] == 0.2
    assert math.isclose(deck.multflt["F2"], 0.2 * 3, rel_tol=1e-15)
    assert deck.where["MULTFLT F2"].endswith("MULTFLT (line 14), record on line 15")


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ("'F' 1 2 1 1 1 1 'X'", r"a face X needs I1 = I2, got 1\.\.2"),
        ("'F' 1 1 1 2 1 1 'Y-'", r"a face Y- needs J1 = J2, got 1\.\.2"),
        ("'F' 1 1 1 1 1 1 'W'", r"face 'W' is not one of X, X-, Y, Y-, Z, Z-"),
        ("'F' 1 1 1 1 1 'Z'", r"expected a name, I1 I2 J1 J2 K1 K2 and a face"),
        ("'F' 1 1 1 1* 1 1 'Z'", r"expected a name, I1 I2 J1 J2 K1 K2 and a face \(none defaulted"),
        ("'F' 4 4 1 1 1 1 'X'", r"box I1\.\.I2 = 4\.\.4 is not within 1\.\.3"),
    ],
)
def test_bad_faults(tmp_path, record, message):
    _raises(
        tmp_path,
        HEAD + f"FAULTS\n {record} /\n/\n",
        r"FAULTS \(line 4\), record on line 5: " + message,
    )


def test_multflt_of_an_unknown_fault(tmp_path):
    _raises(
        tmp_path,
        HEAD + "FAULTS\n 'F1' 1 1 1 1 1 1 X /\n/\nMULTFLT\n 'G*' 0.5 /\n/\n",
        r"MULTFLT \(line 7\), record on line 8: no fault 'G\*'",
    )
    _raises(tmp_path, HEAD + "MULTFLT\n 'F1' -1 /\n/\n", r"the factor must be finite and >= 0")


# -- wells ----------------------------------------------------------------------------------------

WELLS = (
    HEAD
    + """SCHEDULE
WELSPECS
 'INJ' 'G' 1 1 1* 'WATER' /
 'P1' 'G' 3 2 1000 'OIL' /
 P2 G 2 1 /
/
COMPDAT
 'INJ' 2* 1 2 'OPEN' 1* 12.5 0.5 /
 'P1' 0 0 1 1 'SHUT' /
 'P1' 3 2 2 2 1* 1* 1* 0.3 1* 2.0 1* 'X' /
 'P*' 2 2 1 1 'AUTO' /
 'P1' 0 0 1 1 'OPEN' /
/
WCONINJE
 'INJ' 'WATER' 'OPEN' 'RATE' 100 /
/
WCONPROD
 'P*' 'OPEN' 'ORAT' 10 /
/
TSTEP
 1 /
COMPDAT
 'INJ' 3 2 1 1 /
/
WCONINJE
 P2 WATER /
/
"""
)  # WELSPECS on line 5; COMPDAT line 10; TSTEP line 23


def test_wells_items_defaults_and_kinds(tmp_path):
    path = tmp_path / "deck.data"
    path.write_text(WELLS)
    with pytest.warns(AnisphWarning, match=r"TSTEP \(line 23\): the SCHEDULE is read up to"):
        deck = read_deck(path)
    assert list(deck.wells) == ["INJ", "P1", "P2"]
    inj, p1, p2 = deck.wells.values()
    assert (inj.kind, inj.head, inj.reference_depth, inj.phase, inj.group) == (
        "injector",
        (1, 1),
        None,
        "WATER",
        "G",
    )
    # I, J defaulted: the head; K1..K2 = 1..2; the COMPDAT after TSTEP is not read.
    assert [c.ijk for c in inj.completions] == [(1, 1, 1), (1, 1, 2)]
    c = inj.completions[0]
    assert (c.status, c.cf, c.diameter, c.skin, c.direction) == ("OPEN", 12.5, 0.5, 0.0, "Z")
    assert math.isnan(c.kh)
    assert c.where.endswith("COMPDAT (line 10), record on line 11")
    assert (p1.kind, p1.head, p1.reference_depth) == ("producer", (3, 2), 1000.0)
    # (3, 2, 1) first SHUT, then OPEN: replaced in place; then (3, 2, 2), then the template's.
    assert [(c.ijk, c.status) for c in p1.completions] == [
        ((3, 2, 1), "OPEN"),
        ((3, 2, 2), "OPEN"),
        ((2, 2, 1), "AUTO"),
    ]
    second = p1.completions[1]
    assert (second.diameter, second.skin, second.direction) == (0.3, 2.0, "X")
    assert math.isnan(second.cf)
    # P2's WCONINJE comes after TSTEP: still the producer WCONPROD's template made it.
    assert p2.kind == "producer" and p2.control.endswith("WCONPROD (line 20), record on line 21")
    assert [c.ijk for c in p2.completions] == [(2, 2, 1)]
    assert deck.where["schedule end"].endswith("TSTEP (line 23)")


def test_shut_well_status(tmp_path):
    body = WELLS.replace("'P*' 'OPEN' 'ORAT'", "'P2' 'SHUT' 'ORAT'")
    with pytest.warns(AnisphWarning):
        deck = _deck(tmp_path, body)
    assert deck.wells["P2"].status == "SHUT" and deck.wells["P1"].kind is None


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            ("'P*' 2 2 1 1 'AUTO'", "'Q' 2 2 1 1 'AUTO'"),
            r"no well 'Q' in WELSPECS before this COMPDAT",
        ),
        (("'P*' 2 2 1 1 'AUTO'", "'P2' 2 2 2 1"), r"K1 = 2 > K2 = 1"),
        (("'P*' 2 2 1 1 'AUTO'", "'P2' 4 2 1 1"), r"item 2 \(I\) = 4 is not within 1\.\.3"),
        (("'P*' 2 2 1 1 'AUTO'", "'P2' 2 2 1* 1"), r"item 4 \(K1\) may not be defaulted"),
        (("'P*' 2 2 1 1 'AUTO'", "'P2' 2 2 1 1 'CLOSED'"), r"item 6 \(status\) must be OPEN"),
        (("'P*' 2 2 1 1 'AUTO'", "'P2' 2 2 1 1 4* 1 1* 1* 'W'"), r"item 13 \(direction\)"),
        (("'P*' 2 2 1 1 'AUTO'", "'P2' 2 2 1 1 3* -1"), r"item 9 \(diameter\) must be > 0"),
        (("'P*' 'OPEN' 'ORAT'", "'X*' 'OPEN' 'ORAT'"), r"WCONPROD \(line 20\).*no well 'X\*'"),
        (("'P*' 'OPEN' 'ORAT'", "'*LIST' 'OPEN' 'ORAT'"), r"well lists \('\*LIST'\)"),
        ((" P2 G 2 1 /", " P2 G 2 3 /"), r"WELSPECS \(line 5\), record on line 8: item 4"),
        ((" P2 G 2 1 /", " 'P*' G 2 1 /"), r"a well name may not be a template"),
    ],
)
def test_bad_well_records(tmp_path, change, message):
    _raises(tmp_path, WELLS.replace(*change), message)


def test_wells_outside_the_schedule(tmp_path):
    _raises(
        tmp_path, HEAD + "WELSPECS\n 'W' 'G' 1 1 /\n/\n", r"WELSPECS \(line 4\): WELSPECS outside"
    )
