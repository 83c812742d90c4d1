"""The README's code blocks run verbatim, as a new user would paste them."""

import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _python_blocks() -> list[str]:
    with open(os.path.join(ROOT, "README.md")) as fh:
        return re.findall(r"```python\n(.*?)```", fh.read(), flags=re.S)


def test_the_readme_is_a_short_front_door():
    with open(os.path.join(ROOT, "README.md")) as fh:
        text = fh.read()
    assert len(text.splitlines()) <= 300
    assert not re.search(r"\bsessions?\b", text, flags=re.I)
    first = re.search(r"```bash\n(.*?)```", text, flags=re.S).group(1).splitlines()
    assert [line.split()[:2] for line in first] == [["make", "demo"], ["make", "test"]]


@pytest.mark.parametrize("index", range(len(_python_blocks())))
def test_readme_code_blocks_run(index, tmp_path, monkeypatch):
    # relative paths (data/, my_models/) land in a scratch folder; the shipped
    # models/ path of the last block is the repository's own
    monkeypatch.chdir(tmp_path)
    os.symlink(os.path.join(ROOT, "models"), tmp_path / "models")
    exec(compile(_python_blocks()[index], f"README block {index}", "exec"), {})
