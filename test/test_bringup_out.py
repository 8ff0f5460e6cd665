"""bringup's default output: a new folder under runs/ that git ignores, never the committed
results."""

from pathlib import Path
import subprocess

import pytest

from puma_osc.experiment.bringup import default_out

pytestmark = pytest.mark.pure
ROOT = Path(__file__).resolve().parents[1]


def test_the_default_output_is_a_new_folder_under_runs(tmp_path, monkeypatch):
    """runs/<experiment>-<mode>-<date>-<time>; a second one in the same second gets its own."""
    monkeypatch.chdir(tmp_path)
    first = default_out('paper', 'lockstep', now=0.0)
    assert first.parts[0] == 'runs' and first.name.startswith('paper-lockstep-')
    first.mkdir(parents=True)
    second = default_out('paper', 'lockstep', now=0.0)
    assert second != first and not second.exists()


def test_git_ignores_the_runs_folder():
    """A file under runs/ is ignored by the repository's .gitignore."""
    done = subprocess.run(['git', 'check-ignore', '-q', 'runs/paper-lockstep-x/metrics.json'],
                          cwd=ROOT, capture_output=True)
    assert done.returncode == 0
