"""The obstacle benchmark (puma_osc.bench.obstacles): that it runs and prints every target."""

import pytest

from puma_osc.bench import obstacles as bench

pytestmark = pytest.mark.pure


def test_the_benchmark_prints_every_figure_with_its_target(capsys):
    """A short run prints the four cases' obstacle term, the two judged medians, the parts of
    the eight-within case, the interleaved ticks with the judged ratio, and the 1 kHz loop's
    p99 against its target, each with met or MISSED."""
    bench.main(['--repeat', '20', '--loop-s', '0.05'])
    out = capsys.readouterr().out
    for name in bench.CASES:  # parts 1 and 2, and the parts of the eight-within case
        assert out.count(name) == (3 if name == bench.NEAR_CASE else 2), name
    assert out.count('target median <=') == 2
    assert 'computeDistances (coal, 50 pairs)' in out
    assert out.count('with / without') == len(bench.CASES) and 'target <= 1.5:' in out
    assert 'p99' in out and '< 1000 us:' in out
    assert out.count(': met') + out.count(': MISSED') == 4


def test_the_closed_loop_moves_the_crossing_sphere_and_the_arm():
    """The 1 kHz loop ticks as asked, with the obstacle in force the servo sees it within
    rho_0 (the crossing sphere passes the path), without it never."""
    run = bench.crossing_loop(1.2)
    assert run['ticks'] == 1200 and run['times'].shape == (1200,)
    assert run['min_rho'] < 0.05
    bare = bench.crossing_loop(0.05, with_obstacle=False)
    assert bare['min_rho'] == float('inf')
