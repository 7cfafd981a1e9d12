"""The code base passes ruff with the project's settings (ruff.toml: line length 99, single
quotes, pyflakes, pycodestyle, bugbear)."""

from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[2]


def test_ruff_reports_nothing():
    result = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache',
                             '--output-format', 'concise', str(ROOT)],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
