"""Test-wide settings."""

import pytest
from threadpoolctl import threadpool_limits

from budget.cli import main


@pytest.fixture(autouse=True, scope="session")
def one_blas_thread():
    """The product's matrices are small: run BLAS single-threaded, as the command line does."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield


@pytest.fixture
def refused(tmp_path, capsys):
    """check(text, *words): ``budget run`` on a spec of that text exits 2 with one line on
    stderr naming the spec file and holding every word, no traceback, and writes nothing."""
    def check(text: str, *words: str) -> str:
        spec = tmp_path / "broken.toml"
        spec.write_text(text, encoding="utf-8")
        code = main(["run", str(spec), "--json", str(tmp_path / "out.json")])
        err = capsys.readouterr().err
        assert code == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, err
        for word in (str(spec), *words):
            assert word in lines[0], (word, lines[0])
        assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.toml"]
        return lines[0]
    return check
