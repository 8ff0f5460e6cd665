"""The pages (README.md, docs/*.md) show the committed results and type no measured figure.

The rule is in the docstring of ``puma_osc.analysis.pages`` and at the top of docs/testing.md.
"""

from pathlib import Path
import re
import shutil

import pytest

from puma_osc.analysis import pages

pytestmark = pytest.mark.pure

ROOT = Path(__file__).resolve().parents[1]
CACHE = {}


def _pages():
    return pages.pages(ROOT)


def _ids():
    return [str(p.relative_to(ROOT)) for p in _pages()]


def test_readme_is_a_front_door():
    """README.md is at most 300 lines and every docs page it is meant to index exists."""
    text = (ROOT / 'README.md').read_text()
    assert len(text.splitlines()) <= 300
    for link in re.findall(r'\]\((docs/[\w.-]+\.md)', text):
        assert (ROOT / link).is_file(), link


def _index_pages(readme: str) -> list:
    """The pages the README's table of pages (its "Documentation" section) links, in order."""
    section = re.search(r'^## Documentation\n(.*?)(?=^## |\Z)', readme, re.M | re.S)
    assert section, 'README.md has no "## Documentation" section'
    row = re.compile(r'^\| \[[^\]]*\]\(docs/([\w.-]+\.md)\) \|', re.M)
    return row.findall(section.group(1))


def test_every_docs_page_is_in_the_readme_index():
    """Each docs/*.md page has a row in the README's table of pages, and each row a page."""
    index = _index_pages((ROOT / 'README.md').read_text())
    pages_on_disk = sorted(page.name for page in (ROOT / 'docs').glob('*.md'))
    missing = [name for name in pages_on_disk if name not in index]
    assert not missing, f'docs pages without a row in the table of pages of README.md: {missing}'
    assert len(set(index)) == len(index), f'a page has two rows: {index}'
    assert set(index) <= set(pages_on_disk), set(index) - set(pages_on_disk)


def test_the_index_check_sees_a_missing_row():
    """The index parser reads the table's rows only: a page linked elsewhere is not indexed."""
    readme = (ROOT / 'README.md').read_text()
    row = next(line for line in readme.splitlines()
               if line.startswith('| [docs/adaptation.md](docs/adaptation.md) |'))
    assert 'adaptation.md' in _index_pages(readme)
    without = readme.replace(row + '\n', '')
    assert '(docs/adaptation.md' in without
    assert 'adaptation.md' not in _index_pages(without)


@pytest.mark.parametrize('page', _pages(), ids=_ids())
def test_generated_blocks_match_the_committed_results(page):
    """Every generated block of the page equals what the generator makes from results/ now."""
    stale = pages.stale_blocks(page.read_text(), ROOT, CACHE)
    assert not stale, (f'{page.name}: stale blocks {stale}; run python -m '
                       'puma_osc.analysis.pages and commit the page')


def test_the_pages_have_generated_blocks():
    """The README and the experiment pages carry their figures in generated blocks."""
    for rel in ('README.md', 'docs/paper.md', 'docs/spatial.md', 'docs/robustness.md',
                'docs/obstacles.md', 'docs/servo-level.md', 'docs/two-hosts.md',
                'docs/parameters.md', 'docs/benchmarks.md'):
        assert pages.blocks((ROOT / rel).read_text()), rel


@pytest.mark.parametrize('page', _pages(), ids=_ids())
def test_no_measured_figure_typed_by_hand(page):
    """Outside generated blocks and code, no number with a unit but an allowed specification."""
    found = pages.hand_typed(page.read_text())
    assert not found, f'{page.name}: figures typed by hand (line, figure): {found}'


def test_every_allowed_figure_is_used():
    """The allowlist holds only specifications some page states (no stale exemptions)."""
    used = set()
    for page in _pages():
        for line in pages._masked(page.read_text()).splitlines():
            used.update(re.sub(r'\s+', ' ', m.group(0)) for m in pages.FIGURE.finditer(line))
    assert set(pages.ALLOWED) <= used, set(pages.ALLOWED) - used


def _first_number(text: str) -> re.Match:
    return re.search(r'(?<![\w.])\d+\.\d+', text)


def test_an_edited_number_in_a_block_is_caught(tmp_path):
    """Changing one digit inside a generated block of a copy makes --check name that block."""
    root = tmp_path / 'repo'
    shutil.copytree(ROOT / 'results', root / 'results',
                    ignore=shutil.ignore_patterns('*.csv', '*.png', 'bags', 'runs', 'params'))
    shutil.copytree(ROOT / 'docs', root / 'docs')
    shutil.copy(ROOT / 'README.md', root / 'README.md')
    for rel in ('puma_osc/studies/switch.py', 'puma_osc/bench/graph.py',
                'puma_osc/bench/model.py', 'puma_osc/bench/loop.py',
                'puma_osc/bench/obstacles.py'):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / rel, root / rel)
    assert pages.main(['--check', '--root', str(root)]) == 0

    page = root / 'docs' / 'paper.md'
    text = page.read_text()
    block = next(m for m in pages.blocks(text) if m.group(2) == 'paper-table')
    m = _first_number(block.group(3))
    start = block.start(3) + m.start()
    digit = text[start]
    edited = text[:start] + ('1' if digit != '1' else '2') + text[start + 1:]
    page.write_text(edited)
    assert pages.stale_blocks(edited, root) == ['paper-table']
    assert pages.main(['--check', '--root', str(root)]) == 1

    assert pages.main(['--root', str(root)]) == 0
    assert page.read_text() == text
    assert pages.main(['--check', '--root', str(root)]) == 0


def test_a_changed_result_makes_the_block_stale(tmp_path):
    """A results file that disagrees with a page is caught: the figure comes from the file."""
    import json
    root = tmp_path / 'repo'
    (root / 'results' / 'spatial').mkdir(parents=True)
    data = json.loads((ROOT / 'results/spatial/metrics.json').read_text())
    text = (ROOT / 'docs/spatial.md').read_text()
    (root / 'results/spatial/metrics.json').write_text(json.dumps(data))
    assert pages.stale_blocks(text, root) == []
    for run in data['runs']:
        run['path_deviation_max_m'] *= 2.0
    (root / 'results/spatial/metrics.json').write_text(json.dumps(data))
    assert pages.stale_blocks(text, root) == ['spatial-table']


def test_hand_typed_flags_figures_and_spares_code_blocks_and_specifications():
    """The number check finds measured figures in prose, not in code, blocks or the allowlist."""
    text = '\n'.join([
        'The path deviation was 0.044 mm and the latency 0.66 / 1.65 ms.',
        'It ran at 100 Hz; the cruise was within 3 % of V_max = 0.381 m/s.',
        'Torques up to 105.7 N m, 600 ticks/s, 28.2-29.1 us.',
        'Equation 23 and joint 5, a 0.30 m move, a 0.5 s cut.',
        '`inline 12 ms`',
        '```', 'measured 5 ms in a code block', '```',
        '<!-- generated: paper-table -->', '0.076 mm', '<!-- end generated -->',
    ])
    found = [f for _, f in pages.hand_typed(text)]
    assert found == ['0.044 mm', '0.66 / 1.65 ms', '3 %', '105.7 N m', '600 ticks/s',
                     '28.2-29.1 us']


def test_blocks_inside_fenced_code_are_examples():
    """A block's markers shown in a fenced code block are left as they are."""
    text = '```\n<!-- generated: paper-table -->\nexample\n<!-- end generated -->\n```\n'
    assert pages.blocks(text) == []
    assert pages.render(text, ROOT) == text


def test_an_unknown_block_name_is_refused():
    """A page naming a block the generator does not know is an error, not a silent pass."""
    with pytest.raises(pages.PagesError, match='unknown generated block'):
        pages.render('<!-- generated: no-such-block -->\n<!-- end generated -->\n', ROOT)


def test_fidelity_targets_come_from_the_named_constants():
    """The fidelity table's limits are fidelity.py's constants, not typed figures."""
    text = pages.fidelity_targets(ROOT)
    assert f'<= {pages.fidelity.PATH_DEVIATION_M:g}' in text
    assert f'>= {pages.fidelity.PD_RATIO:g}' in text


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r'[^\w\- ]', '', heading.strip().lower())
    return text.replace(' ', '-')


def _anchors(path: Path) -> set:
    text = pages.FENCE.sub('', path.read_text())
    return {_slug(m.group(1)) for m in re.finditer(r'^#+ (.+)$', text, re.M)}


@pytest.mark.parametrize('page', _pages(), ids=_ids())
def test_links_resolve(page):
    """Every relative link of the page names a file of the repository (and a heading in it)."""
    text = pages.FENCE.sub('', page.read_text())
    bad = []
    for target in re.findall(r'\]\(([^)\s]+)\)', text):
        if re.match(r'[a-z]+:', target):
            continue
        rel, _, anchor = target.partition('#')
        path = (page.parent / rel).resolve() if rel else page
        if not path.exists():
            bad.append(target)
        elif anchor and path.suffix == '.md' and anchor not in _anchors(path):
            bad.append(target)
    assert not bad, f'{page.name}: broken links {bad}'
