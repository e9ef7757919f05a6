import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "src"))

import pytest  # noqa: E402


@pytest.fixture(params=["compiled", "numpy"])
def engine(request, monkeypatch):
    """Run a test with each reader engine: "auto" resolves to the one named (the compiled one
    is skipped where it was not built)."""
    from usblcal.read.telegrams import engine_compiled
    if request.param == "compiled" and engine_compiled._cscan is None:
        pytest.skip("the compiled reader (_scan) was not built")
    if request.param == "numpy":
        monkeypatch.setattr(engine_compiled, "_cscan", None)
    return request.param
