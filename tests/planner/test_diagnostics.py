"""planner.diagnostics: the row blocks of a transcription and their sizes, on the point mass."""

import pytest

from planner.diagnostics import conditioning, format_table, main
from planner.problem import Mesh, Method
from planner.transcription import Transcription
from tests.planner.test_transcription import point_mass_problem

pytestmark = [pytest.mark.offline, pytest.mark.slow(rank=14)]


def _transcription(end_degree):
    degrees = (end_degree,) + (5,) * 10 + (end_degree,)
    return Transcription(point_mass_problem(), Method(mesh=Mesh.of_degrees(degrees),
                                                      dense_points=5))


def test_row_blocks_tile_the_constraints_in_order():
    tr = _transcription(5)
    first = 0
    for _name, start, rows in tr.row_blocks:
        assert start == first and rows > 0
        first += rows
    assert first == tr.lbg.size
    names = [name for name, _, _ in tr.row_blocks]
    assert len(names) == len(set(names))
    assert {"dynamics", "J at the hover ends", "J <= jmax between nodes"} <= set(names)


def test_hover_end_jerk_row_hessian_grows_with_the_end_degree():
    # The squared |V''| row at the hover ends: its Hessian is 2 D2' D2 / j^2, D2 the
    # end's second-derivative weights, which grow about as degree^4 (measured: 3.4e6 at
    # degree 5, 6.6e8 at 10, a ratio of 195; paper-2's is 3.9e6 and 7.6e8). The
    # dynamics rows do not change with the end degree.
    low = {b.block: b for b in conditioning(_transcription(5))}
    high = {b.block: b for b in conditioning(_transcription(10))}
    ends = high["J at the hover ends"].hessian_max / low["J at the hover ends"].hessian_max
    assert ends > 100.0
    assert high["dynamics"].hessian_max == pytest.approx(low["dynamics"].hessian_max)
    # at the guess the end rows hold (the guess's jerk is 0.98 of the limit)
    assert low["J at the hover ends"].violation_max < 0.0
    table = format_table(list(low.values()))
    assert "J at the hover ends" in table and table.count("\n") == len(low)


def test_bad_example_is_one_line_and_exit_2(capsys):
    assert main(["--example", "paper-9"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "unknown example 'paper-9'" in err


def test_a_bad_degrees_value_says_what_is_expected(capsys):
    assert main(["--degrees", "8,five,8"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--degrees expects comma-separated degrees or KxD" in err
