"""The parameter-level benchmark (puma_osc.bench.model): what it compares, and that it runs."""

import pinocchio as pin
import pytest

from puma_osc.bench import model as bench
from puma_osc.core import model as pm
from puma_osc.core import opspace
from puma_osc.core.opspace import OperationalSpaceModel

pytestmark = pytest.mark.pure


def _pinocchio_calls(monkeypatch, fn) -> list:
    """The names of the Pinocchio functions fn() calls, in order."""
    calls = []
    for name in dir(pin):
        obj = getattr(pin, name)
        if type(obj).__module__ == 'Boost.Python' and type(obj).__name__ == 'function':
            def wrapper(*args, _obj=obj, _name=name, **kwargs):
                calls.append(_name)
                return _obj(*args, **kwargs)
            monkeypatch.setattr(pin, name, wrapper)
    fn()
    monkeypatch.undo()
    return calls


@pytest.mark.parametrize('coords', ['planar', 'spatial'])
def test_the_floor_is_the_pinocchio_calls_of_an_evaluation(monkeypatch, coords):
    """The benchmark's floor makes exactly the Pinocchio calls evaluate() makes, in order."""
    osm = OperationalSpaceModel(pm.build_model(), coords)
    q = bench.bench_configuration(coords)
    evaluation = _pinocchio_calls(monkeypatch, lambda: osm.evaluate(q))
    floor = _pinocchio_calls(monkeypatch, bench.floor_calls(osm, q))
    assert evaluation == floor
    assert evaluation.count('computeCoriolisMatrix') == osm.m


def test_the_benchmark_prints_every_figure_with_its_target(capsys):
    """A short run prints, for both coordinates, the medians, the p99 and the two verdicts."""
    bench.main(['--n', '20'])
    out = capsys.readouterr().out
    for coords in ('planar', 'spatial'):
        assert coords in out
    assert out.count('eval/floor') == 2 and out.count('<= 3:') == 2
    assert out.count('eval median') == 2 and out.count('p99') >= 4


@pytest.mark.parametrize('coords', ['planar', 'spatial'])
def test_the_python_part_is_the_evaluation_without_pinocchio(monkeypatch, coords):
    """python_part's cached evaluation makes no Pinocchio call, gives what the evaluation
    gives (the cache answers as Pinocchio did) and puts Pinocchio back afterwards."""
    osm = OperationalSpaceModel(pm.build_model(), coords)
    q = bench.bench_configuration(coords)
    want = osm.evaluate(q)
    cached, calls_alone = bench.python_part(osm, q)
    got = []
    assert _pinocchio_calls(monkeypatch, lambda: got.append(cached())) == []
    assert _pinocchio_calls(monkeypatch, calls_alone) == []
    for name in ('x', 'J', 'Lambda', 'Pi', 'p'):
        assert (getattr(got[0], name) == getattr(want, name)).all(), name
    assert opspace.pin is pin
    assert 'computeCoriolisMatrix' in _pinocchio_calls(monkeypatch, lambda: osm.evaluate(q))
