"""The README's Python example runs as written (its execution cut to the plan's first presses)."""

import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def python_example() -> str:
    text = README.read_text()
    found = re.search(r"<!-- python-example:[^>]*-->\n```python\n(.*?)```", text, re.S)
    assert found, "README.md has lost its marked Python example"
    return found.group(1)


def test_the_readme_python_example_plans_and_executes(tmp_path):
    code = python_example()
    # The whole plan takes two minutes in the physics; its first four presses show that the calls work.
    cut = code.replace("plan.indices, plan.yaws,", "plan.indices[:4], plan.yaws[:4],")
    assert cut != code, "the example no longer executes plan.indices, plan.yaws: update this test"
    done = subprocess.run([sys.executable, "-c", cut], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr
    planned, executed = done.stdout.splitlines()
    presses, predicted = re.match(r"(\d+) presses, predicted coverage ([\d.]+)%, path [\d.]+ m", planned).groups()
    assert 20 <= int(presses) <= 45 and float(predicted) == 100.0
    coverage, failed = re.match(r"executed coverage ([\d.]+)%, (\d+) presses failed", executed).groups()
    # Four presses of some 30 that cover the bowl together (one press touches about a tenth of it,
    # the first four 17% on this machine; some presses are twins at one point): a share, none failed.
    assert 8.0 < float(coverage) < 60.0 and int(failed) == 0
