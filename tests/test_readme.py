"""The README's library example runs and says what it claims: D = sigma1 sigma2 (9.39)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_library_example_runs_and_reaches_the_complementary_filter_variance():
    (code,) = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    estimate = namespace["estimate"]
    assert estimate.mode == "normal"
    assert estimate.position[0] == pytest.approx(30.0 * 4999.5, abs=150.0)
    assert estimate.var_position[0] == pytest.approx(1e3 * 1.0, rel=0.05)  # sigma1 sigma2, region 1 of ch. 9
