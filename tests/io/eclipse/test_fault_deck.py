"""A deck of one's own with a fault of half a cell's throw, read as a user would: the connections
across the fault and their areas are the hand-computed overlaps, MULTFLT scales exactly those, and
the deck case's default solve is the two-point solution worked by hand."""

from __future__ import annotations

import numpy as np
import pytest

import anisph
from anisph.io.cornerpoint.grid import DARCY
from anisph.io.cornerpoint.transmissibility import transmissibilities

# Two columns of two 10 x 10 x 10 ft cells on vertical pillars; the right column is thrown down
# by 5 ft along the pillars at x = 10 (the fault 'F'). Left k = 1 spans depths 0..10, k = 2
# 10..20; right k = 1 5..15, k = 2 15..25.
DECK = """RUNSPEC
DIMENS
2 1 2 /
FIELD
GRID
SPECGRID
2 1 2 1 F /
COORD
0 0 0 0 0 30   10 0 0 10 0 30   20 0 0 20 0 30
0 10 0 0 10 30 10 10 0 10 10 30 20 10 0 20 10 30 /
ZCORN
0 0 5 5  0 0 5 5  10 10 15 15  10 10 15 15
10 10 15 15  10 10 15 15  20 20 25 25  20 20 25 25 /
PERMX
4*{k} /
PERMY
4*{k} /
PERMZ
4*{k} /
PORO
4*0.2 /
FAULTS
'F' 1 1 1 1 1 2 'X' /
/
MULTFLT
'F' {mult} /
/
SCHEDULE
WELSPECS
'INJ' 'G' 1 1 1* 'WATER' /
'PROD' 'G' 2 1 1* 'OIL' /
/
COMPDAT
'INJ' 1 1 1 1 'OPEN' 1* 1* 0.5 /
'PROD' 2 1 2 2 'OPEN' 1* 1* 0.5 /
/
WCONINJE
'INJ' 'WATER' 'OPEN' 'BHP' 2* 1 /
/
WCONPROD
'PROD' 'OPEN' 'BHP' 5* 0 /
/
END
"""


def _grid(tmp_path, k=100.0, mult=0.1):
    path = tmp_path / "FAULT2.DATA"
    path.write_text(DECK.format(k=k, mult=mult))
    return path, anisph.read_grid(path)


def _pairs(grid):
    c = grid.connections
    ijk = grid.ijk()
    return {
        (tuple(ijk[a]), tuple(ijk[b])): f for f, (a, b) in enumerate(zip(c.a, c.b, strict=True))
    }


def test_connections_across_the_fault_are_the_overlaps(tmp_path):
    _, grid = _grid(tmp_path)
    c = grid.connections
    pairs = _pairs(grid)
    # By hand: left (1,1,1) [0, 10] meets right (2,1,1) [5, 15] on 5 ft; left (1,1,2) [10, 20]
    # meets right (2,1,1) on [10, 15] and right (2,1,2) [15, 25] on [15, 20]; left k = 1 and
    # right k = 2 do not touch. Each overlap is 5 ft x 10 ft; the two vertical faces 10 x 10.
    across = {
        ((1, 1, 1), (2, 1, 1)): False,
        ((1, 1, 2), (2, 1, 1)): True,
        ((1, 1, 2), (2, 1, 2)): False,
    }
    vertical = [((1, 1, 1), (1, 1, 2)), ((2, 1, 1), (2, 1, 2))]
    assert c.n == 5
    assert set(pairs) == set(across) | set(vertical)
    for pair, nnc in across.items():
        f = pairs[pair]
        np.testing.assert_allclose(c.area[f], [50.0, 0.0, 0.0], atol=1e-12)
        assert bool(c.nnc[f]) is nnc
        assert c.multiplier[f] == pytest.approx(0.1)
    for pair in vertical:
        f = pairs[pair]
        np.testing.assert_allclose(c.area[f], [0.0, 0.0, 100.0], atol=1e-12)
        assert not c.nnc[f]
        assert c.multiplier[f] == 1.0


def test_multflt_scales_exactly_the_fault_connections(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _, with_fault = _grid(tmp_path / "a")
    _, open_fault = _grid(tmp_path / "b", mult=1.0)
    ratio = transmissibilities(with_fault) / transmissibilities(open_fault)
    pairs = _pairs(with_fault)
    fault = [pairs[p] for p in pairs if p[0][0] == 1 and p[1][0] == 2]
    others = [f for f in range(len(ratio)) if f not in fault]
    np.testing.assert_allclose(ratio[fault], 0.1, rtol=1e-14)
    np.testing.assert_allclose(ratio[others], 1.0, rtol=1e-14)


def test_transmissibility_across_the_fault_by_hand(tmp_path):
    _, grid = _grid(tmp_path)
    t = transmissibilities(grid)
    # The NNC (1,1,2)-(2,1,1): each half k |A.D| / |D|^2 = 100 * 50 * 5 / 25 = 1000 mD ft (D from
    # the cell's corner mean to the centre of its own face, 5 ft), in series 500, times MULTFLT.
    f = _pairs(grid)[((1, 1, 2), (2, 1, 1))]
    assert t[f] == pytest.approx(0.1 * 500.0 * DARCY["FIELD"], rel=1e-12)


def test_the_deck_case_solves_the_faulted_deck_as_worked_by_hand(tmp_path):
    """Fixed wells: INJ holds (1,1,1) at 1, PROD holds (2,1,2) at 0; the free cells (1,1,2) and
    (2,1,1) balance their four connections. With T_v = 100 * 100 * 5 / 25 halves in series (1000)
    and the fault's T_f = 0.1 * 500 = 50, by hand: the equations of p_a = p(1,1,2), p_b =
    p(2,1,1) are T_v (1 - p_a) + T_f (p_b - p_a) + T_f (0 - p_a) = 0 and
    T_f (1 - p_b) + T_f (p_a - p_b) + T_v (0 - p_b) = 0."""
    path, _ = _grid(tmp_path)
    case = anisph.cases.get_case("deck", path=str(path), wells="fixed")
    cloud = case.cloud()
    solution = anisph.solve(case.problem(cloud))
    tv, tf = 1000.0, 50.0
    matrix = np.array([[tv + 2 * tf, -tf], [-tf, tf + tf + tv]])
    pa, pb = np.linalg.solve(matrix, [tv, tf])
    ijk = [tuple(r) for r in cloud.fields["ijk"]]
    p = dict(zip(ijk, solution.pressure, strict=True))
    assert p[(1, 1, 2)] == pytest.approx(pa, rel=1e-10)
    assert p[(2, 1, 1)] == pytest.approx(pb, rel=1e-10)
    rate = tv * (1 - pa) + tf * (1 - pb)
    assert solution.well_rates["INJ"] == pytest.approx(rate, rel=1e-10)
    assert solution.well_rates["PROD"] == pytest.approx(-rate, rel=1e-10)
