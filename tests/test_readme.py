"""The README's example runs and prints what the README says."""

import contextlib
import io
import re

from conftest import REPO


def test_readme_example_runs():
    text = (REPO / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {})
    lines = out.getvalue().splitlines()
    assert abs(float(lines[0]) - 100.0) < 1e-6
    assert "0.92195445" in lines[1]


def test_readme_names_the_two_setup_commands():
    text = (REPO / "README.md").read_text()
    assert "pip install . && locojax demo" in text
    ci = (REPO / ".ci" / "run").read_text()
    command = re.search(r'pip install "\.\[test\]" && python -m pytest[^\n#`]*', text).group(0).strip()
    assert command in ci, "the README's test command must be the one CI runs"
