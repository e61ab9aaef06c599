"""Running the ``reflectfit`` command in a subprocess, as a user would, and checking its error contract."""

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def run_cli(*args, cwd=None, timeout=600):
    env = dict(os.environ)
    env.pop("REFLECTFIT_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "reflectfit", *map(str, args)], cwd=cwd or REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


def assert_one_line_error(result, *must_contain):
    """Exit ≠ 0, exactly one line on stderr starting with 'reflectfit', no traceback."""
    assert result.returncode != 0, result.stdout
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout
    assert lines[0].startswith("reflectfit"), lines[0]
    for text in must_contain:
        assert text in lines[0], lines[0]
    return lines[0]
