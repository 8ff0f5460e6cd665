"""The robustness report prints numbers from the run it reports, never figures typed in prose."""

import ast
import copy
import inspect
import json
from pathlib import Path
import re

import pytest

from puma_osc.studies.robustness import report

pytestmark = pytest.mark.pure

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / 'results' / 'robustness' / 'robustness.json'

# What a literal piece of report text may contain with digits in it: names (alpha_0, tau2,
# x2, payload_0.5kg, puma_osc.control.bounds), unit exponents (m/s^2), equation numbers
# ("eq. 25", "eq. (25)", "eqs. (24)-(26)") and the time origin ("t = 0", "t in [0, ").
_ALLOWED = re.compile(r'eqs?\. \(?\d+\)?(?:-\(\d+\))?|\(\d+\)|'
                      r'nu < 1|Table \d|\b1/|\^-?\d|t = 0|\[0, |[A-Za-z_][\w.]*')


def _literal_pieces(node):
    """The literal text of the string constants under ``node`` (f-string expressions and their
    format specs excluded)."""
    for sub in ast.walk(node):
        if isinstance(sub, ast.JoinedStr):
            for v in sub.values:
                if isinstance(v, ast.Constant) and isinstance(v.value, str):
                    yield v.value
        elif isinstance(sub, ast.Constant) and isinstance(sub.value, str):
            yield sub.value


def _format_specs(tree) -> set:
    specs = set()
    for sub in ast.walk(tree):
        if isinstance(sub, ast.FormattedValue) and sub.format_spec is not None:
            for v in sub.format_spec.values:
                if isinstance(v, ast.Constant):
                    specs.add(id(v))
    return specs


@pytest.mark.parametrize('name', ['findings', 'write_markdown', 'check_targets', 'table_rows',
                                  'velocity_pd_comparison', 'bounds_rows'])
def test_report_text_types_no_figures(name):
    """No string literal of the report's text holds a number: every figure is formatted from
    the results or a named constant (a typed '10.9 rad/s^2' or '186 N m' fails this test)."""
    tree = ast.parse(inspect.getsource(getattr(report, name)))
    skip = _format_specs(tree)
    bad = []
    for sub in ast.walk(tree):
        if isinstance(sub, ast.JoinedStr):
            pieces = [v.value for v in sub.values
                      if isinstance(v, ast.Constant) and id(v) not in skip]
        elif isinstance(sub, ast.Constant) and isinstance(sub.value, str) and id(sub) not in skip:
            pieces = [sub.value]
        else:
            continue
        for piece in pieces:
            rest = _ALLOWED.sub('', piece)
            if re.search(r'\d', rest):
                bad.append(piece)
    # format specs such as '.3g' and the docstring are not report text
    doc = ast.get_docstring(tree.body[0]) or ''
    bad = [b for b in bad if b not in doc and not re.fullmatch(r'[.\d]*[a-z%]?', b)]
    assert not bad, f'{name}: figures typed into the report text: {bad}'


def test_figure_captions_type_no_figures():
    """The figure captions describe what is drawn; they claim no measured number."""
    for key, caption in report.FIGURE_CAPTIONS.items():
        assert not re.search(r'\d', _ALLOWED.sub('', caption)), (key, caption)


def _scale_floats(obj, factor):
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return obj * factor
    if isinstance(obj, list):
        return [_scale_floats(v, factor) for v in obj]
    if isinstance(obj, dict):
        return {k: _scale_floats(v, factor) for k, v in obj.items()}
    return obj


def test_the_findings_follow_the_results():
    """On the committed matrix every finding is filled (no '?'); with every measured float
    scaled by 1.37 every bullet that states a figure changes."""
    results = [s for s in json.loads(COMMITTED.read_text())['scenarios'] if 'error' not in s]
    before = report.findings(results)
    assert not any('?' in line for line in before), [x for x in before if '?' in x]
    after = report.findings(_scale_floats(copy.deepcopy(results), 1.37))
    for a, b in zip(before, after, strict=True):
        if re.search(r'\d+\.\d', a):
            assert a != b, a
