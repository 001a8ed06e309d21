"""The deck tokenizer: forms of data, defaults and repeats, quotes, comments, INCLUDE, errors."""

from __future__ import annotations

import gzip
import re

import numpy as np
import pytest

from anisph.io.eclipse.parser import read_keywords

FORMATS = {
    "GRID": "none",
    "SCHEDULE": "none",
    "TITLE": "text",
    "PERMX": "array",
    "ZCORN": "array",
    "DIMENS": "record",
    "COMPDAT": "records",
    "COPY": "records",
}


def _read(tmp_path, body, name="deck.data", formats=FORMATS):
    path = tmp_path / name
    path.write_text(body)
    return list(read_keywords(path, formats))


def _raises(tmp_path, body, pattern, name="bad.data"):
    with pytest.raises(ValueError, match=re.escape(name) + ".*" + pattern):
        _read(tmp_path, body, name)


# -- the forms ------------------------------------------------------------------------------------


def test_arrays_repeats_comments_and_lines(tmp_path):
    body = """-- a comment
GRID   -- section
PERMX  -- the data follow
 1 2*3.5 -- two repeats
   4e2 /  text after the slash is commentary
DIMENS
 4 3 2/
"""
    grid, permx, dimens = _read(tmp_path, body)
    assert (grid.name, grid.line) == ("GRID", 2)
    assert (permx.name, permx.line) == ("PERMX", 3)
    np.testing.assert_array_equal(permx.values, [1.0, 3.5, 3.5, 400.0])
    assert permx.where == f"{tmp_path / 'deck.data'}: PERMX (line 3)"
    assert dimens.line == 6
    assert [r.items for r in dimens.records] == [("4", "3", "2")]
    assert dimens.records[0].line == 7


def test_record_defaults_repeats_and_quotes(tmp_path):
    body = """SCHEDULE
COMPDAT
 'W 1'  2*  3 3*'OPEN' 1* 0.5 -- 'not a -- quote'
   "B--2" /
 W2 0 0 1 2 /   -- a bare name
/
"""
    _, compdat = _read(tmp_path, body)
    first, second = compdat.records
    # 'W 1', two defaults, 3, OPEN three times, one default, 0.5, then the quoted "B--2".
    assert first.items == ("W 1", None, None, "3", "OPEN", "OPEN", "OPEN", None, "0.5", "B--2")
    assert first.line == 3
    assert second.items == ("W2", "0", "0", "1", "2")
    assert second.line == 5


def test_title_text(tmp_path):
    _, _, dimens = _read(tmp_path, "GRID\nTITLE\n  SPE 9 model / x\nDIMENS\n1 1 1 /\n")
    title = _read(tmp_path, "TITLE\n\n  SPE 9 model / x\n")[0]
    assert title.text == "SPE 9 model / x"
    assert dimens.records[0].items == ("1", "1", "1")


def test_skipped_keywords_pass_multi_record_tables(tmp_path):
    body = """GRID
PVTO
0  14.7 1 1.2 /
1.5 4000 1.12 0.94
     4600 1.11 0.94 /
/
NOECHO
RPTGRID
 PERMX DIMENS /
TUNING
 1 /
 /
 12 2 /
SUMMARY_FLAG
PERMX
 5 /
"""
    kws = _read(tmp_path, body)
    assert [(k.name, k.skipped, k.has_data) for k in kws] == [
        ("GRID", False, False),
        ("PVTO", True, True),
        ("NOECHO", True, False),
        ("RPTGRID", True, True),  # RPT*: to its '/', bare keyword names included
        ("TUNING", True, True),
        ("SUMMARY_FLAG", True, False),
        ("PERMX", False, False),
    ]
    assert kws[-1].line == 15
    np.testing.assert_array_equal(kws[-1].values, [5.0])


def test_bare_words_in_skipped_data_are_not_keywords(tmp_path):
    # FIELD (a keyword without data) starting a data line with more on it is GCONPROD's group;
    # a keyword with data (PERMX) starts a keyword, its data on its own line or not.
    body = "SCHEDULE\nGCONPROD\n FIELD ORAT 1000 /\n/\nWOPR\n PROD1\nPERMX 2 /\nGRID\n"
    kws = _read(tmp_path, body, formats={**FORMATS, "FIELD": "none"})
    assert [(k.name, k.line, k.skipped, k.has_data) for k in kws] == [
        ("SCHEDULE", 1, False, False),
        ("GCONPROD", 2, True, True),
        ("WOPR", 5, True, False),  # PROD1, alone on its line, reads as a keyword
        ("PROD1", 6, True, False),
        ("PERMX", 7, False, False),
        ("GRID", 8, False, False),
    ]
    np.testing.assert_array_equal(kws[4].values, [2.0])


def test_gzip_deck(tmp_path):
    path = tmp_path / "deck.data.gz"
    path.write_bytes(gzip.compress(b"PERMX\n3*2 /\n"))
    (permx,) = read_keywords(path, FORMATS)
    np.testing.assert_array_equal(permx.values, [2.0, 2.0, 2.0])


# -- INCLUDE, ENDINC, END -------------------------------------------------------------------------


def test_include_nested_relative_to_the_including_file(tmp_path):
    (tmp_path / "inc" / "deeper").mkdir(parents=True)
    (tmp_path / "inc" / "a.inc").write_text("PERMX\n1 /\nINCLUDE\n 'deeper/b.inc' /\nPERMX\n3 /\n")
    (tmp_path / "inc" / "deeper" / "b.inc").write_text("PERMX\n2 /\nENDINC\nPERMX\n99 /\n")
    kws = _read(tmp_path, "INCLUDE\n 'inc/a.inc' /\nPERMX\n4 /\nEND\nPERMX\n5 /\n")
    assert [float(k.values[0]) for k in kws] == [1.0, 2.0, 3.0, 4.0]
    assert [k.file.name for k in kws] == ["a.inc", "b.inc", "a.inc", "deck.data"]
    assert kws[1].where == f"{tmp_path / 'inc' / 'deeper' / 'b.inc'}: PERMX (line 1)"


def test_include_falls_back_to_the_top_deck_folder(tmp_path):
    # Eclipse resolves INCLUDE against the top deck's folder: inc/a.inc names 'inc/b.inc'.
    (tmp_path / "inc").mkdir()
    (tmp_path / "inc" / "a.inc").write_text("INCLUDE\n 'inc/b.inc' /\n")
    (tmp_path / "inc" / "b.inc").write_text("PERMX\n7 /\n")
    (permx,) = _read(tmp_path, "INCLUDE\n 'inc/a.inc' /\n")
    assert float(permx.values[0]) == 7.0


def test_end_inside_an_include_ends_the_deck(tmp_path):
    (tmp_path / "a.inc").write_text("PERMX\n1 /\nEND\n")
    kws = _read(tmp_path, "INCLUDE\n a.inc /\nPERMX\n2 /\n")
    assert [float(k.values[0]) for k in kws] == [1.0]


def test_include_cycle(tmp_path):
    (tmp_path / "a.inc").write_text("-- one\nINCLUDE\n 'deck.data' /\n")
    with pytest.raises(ValueError, match=r"a\.inc: INCLUDE \(line 2\): include cycle: deck\.data"):
        _read(tmp_path, "INCLUDE\n 'a.inc' /\n")


def test_include_missing(tmp_path):
    _raises(
        tmp_path,
        "GRID\nINCLUDE\n 'nowhere.inc' /\n",
        r"INCLUDE \(line 2\).*nowhere\.inc.*not found",
    )


def test_include_needs_one_name(tmp_path):
    _raises(tmp_path, "INCLUDE\n a b /\n", r"INCLUDE \(line 1\): expected one file name")


# -- errors ---------------------------------------------------------------------------------------


def test_array_not_terminated_before_a_keyword(tmp_path):
    _raises(
        tmp_path,
        "PERMX\n1 2\n3\nDIMENS\n1 1 1 /\n",
        r"PERMX \(line 1\): data not terminated by '/' before keyword DIMENS \(line 4\)",
    )


def test_array_not_terminated_at_the_end(tmp_path):
    _raises(tmp_path, "GRID\nPERMX\n1 2\n", r"PERMX \(line 2\): data not terminated by '/'.*end")


def test_nan_and_inf_are_numbers_not_keywords(tmp_path):
    (permx,) = _read(tmp_path, "PERMX\n1\nnan\nINF /\n")
    assert np.isnan(permx.values[1]) and np.isinf(permx.values[2])


def test_record_not_terminated_before_a_keyword(tmp_path):
    _raises(
        tmp_path,
        "DIMENS\n 1 2 3\nGRID\nPERMX\n 6*1 /\n",
        r"DIMENS \(line 1\): data not terminated by '/' before keyword GRID \(line 3\)",
    )


def test_records_not_closed_before_a_keyword(tmp_path):
    _raises(
        tmp_path,
        "COPY\n PERMX PERMY /\nDIMENS\n 1 1 1 /\n",
        r"COPY \(line 1\): records not closed by a lone '/' before keyword DIMENS \(line 3\)",
    )


def test_records_not_closed_at_the_end(tmp_path):
    _raises(tmp_path, "COPY\n PERMX PERMY /\n", r"COPY \(line 1\): records not closed")


def test_unmatched_quote(tmp_path):
    _raises(
        tmp_path,
        "SCHEDULE\nCOMPDAT\n 'W1 1 1 /\n/\n",
        r"COMPDAT \(line 2\): unmatched quote on line 3",
    )


def test_data_outside_a_keyword(tmp_path):
    _raises(
        tmp_path,
        "PERMX\n 1 2 / \n 3 4 /\n",
        r"line 3: expected a keyword, got '3' \(data outside a keyword",
    )


def test_stray_slash(tmp_path):
    _raises(tmp_path, "COPY\n A B /\n/\n/\n", r"line 4: expected a keyword, got '/'")


@pytest.mark.parametrize("token", ["0*5", "3*", "x*2", "2.5*1"])
def test_bad_repeat_in_an_array(tmp_path, token):
    _raises(
        tmp_path,
        f"GRID\nPERMX\n1 1\n1 {token} /\n",
        rf"PERMX \(line 2\): bad repeat '{re.escape(token)}' on line 4",
    )


def test_bad_repeat_in_a_record(tmp_path):
    _raises(tmp_path, "DIMENS\n 0* 1 /\n", r"DIMENS \(line 1\): bad repeat '0\*' on line 2")


@pytest.mark.parametrize("token", ["1.0e", "abc", "1.5.2"])
def test_bad_number(tmp_path, token):
    _raises(
        tmp_path,
        f"-- c\nPERMX\n1 1\n2 {token} 3 /\n",
        rf"PERMX \(line 2\): bad number '{re.escape(token)}' on line 4",
    )


def test_unknown_form(tmp_path):
    with pytest.raises(ValueError, match=r"formats: unknown forms \{'PERMX': 'table'\}"):
        _read(tmp_path, "PERMX\n1 /\n", formats={"PERMX": "table"})


def test_no_such_file(tmp_path):
    with pytest.raises(ValueError, match=r"nothere\.data: no such file"):
        list(read_keywords(tmp_path / "nothere.data", FORMATS))
