"""Every Python block of docs/recipes.md runs as it stands and exits 0, against a private server
from the installed package: the documented recipes cannot rot."""

import pathlib
import re
import subprocess
import sys

import pytest

DOC = pathlib.Path(__file__).resolve().parents[2] / "docs" / "recipes.md"


def _recipes():
    """(heading, code) for each ```python block, named by the section it is in."""
    text = DOC.read_text()
    out = []
    for match in re.finditer(r"^```python\n(.*?)^```", text, re.S | re.M):
        heading = re.findall(r"^## (.*)$", text[:match.start()], re.M)[-1]
        out.append(pytest.param(match.group(1), id=heading.split(" (")[0]))
    return out


def test_every_recipe_is_found():
    assert len(_recipes()) >= 2


@pytest.mark.parametrize("code", _recipes())
def test_recipe_runs(tmp_path, code):
    body = [line for line in code.splitlines()
            if line.strip() and not line.startswith(("import ", "from "))]
    assert len(body) <= 15  # a recipe stays short
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
