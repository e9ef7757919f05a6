"""The optional C extensions are optional only where nothing can compile them: where a C
compiler is on the PATH (CI, and any machine that installs usblcal from source with one), a
build error must not pass silently as the slower numpy path (setup.py marks the extensions
optional, so pip would only warn)."""

import importlib
import shutil
import sysconfig
from pathlib import Path

import pytest

EXTENSIONS = ("usblcal.read.telegrams._scan", "usblcal.estimate._normal", "usblcal.correct._linepass")


def _compiler() -> str | None:
    """The C compiler Python builds extensions with, where it and Python's headers are here."""
    cc = (sysconfig.get_config_var("CC") or "cc").split()[0]
    headers = Path(sysconfig.get_paths()["include"]) / "Python.h"
    return shutil.which(cc) if headers.exists() else None


@pytest.mark.skipif(_compiler() is None, reason="no C compiler or no Python headers: the numpy paths are expected")
@pytest.mark.parametrize("name", EXTENSIONS)
def test_every_extension_was_built_where_a_compiler_is(name):
    try:
        importlib.import_module(name)
    except ImportError as exc:
        pytest.fail(f"{name} was not built although {_compiler()} is on the PATH ({exc}); reinstall with "
                    f"'pip install -v' to see the compiler's error")


@pytest.mark.parametrize("name", EXTENSIONS)
def test_no_extension_is_older_than_its_source(name):
    """In a checkout installed in place (pip install -e), a failed rebuild leaves the last
    good build behind, which imports fine and would be tested instead of the source."""
    try:
        mod = importlib.import_module(name)
    except ImportError:
        pytest.skip(f"{name} not built")
    built = Path(mod.__file__)
    source = built.with_name(name.rsplit(".", 1)[1] + ".c")
    if not source.exists():
        pytest.skip("an installed copy: its source is not beside it")
    assert source.stat().st_mtime <= built.stat().st_mtime, (
        f"{source} is newer than {built.name}: its last build failed or was not run ('pip install -v -e .')")
