"""Start-up cost: ``import usblcal`` and ``usblcal --version`` import no heavy dependency,
the command line imports a command's modules when it runs, and the lazy package exports
(PEP 562, usblcal._lazy) still give every public name."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

HEAVY = ("matplotlib", "polars", "pyproj", "scipy")
PACKAGES = ["usblcal", "usblcal.read", "usblcal.correct", "usblcal.estimate", "usblcal.design", "usblcal.report",
            "usblcal.simulate", "usblcal.verify", "usblcal.align", "usblcal.errors"]


def _heavy_after(code: str) -> list[str]:
    """The heavy modules a fresh interpreter holds after running ``code``."""
    probe = f"{code}\nimport sys\nprint('HEAVY:' + ','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return [m for m in out.stdout.strip().splitlines()[-1].removeprefix("HEAVY:").split(",") if m]


def test_import_usblcal_pulls_no_heavy_dependency():
    assert _heavy_after("import usblcal") == []


def test_version_in_a_subprocess_imports_no_heavy_dependency():
    code = ("from usblcal.cli import main\n"
            "try:\n    main(['--version'])\nexcept SystemExit as e:\n    assert e.code == 0, e.code")
    assert _heavy_after(code) == []
    out = subprocess.run([sys.executable, "-m", "usblcal", "--version"], capture_output=True, text=True, timeout=120)
    from usblcal import __version__
    assert out.returncode == 0 and out.stdout.strip() == f"usblcal {__version__}"


def test_building_the_command_line_imports_no_figures_projections_or_scipy():
    # every command's parser, as `usblcal boxin ...` builds them: figures only when a command draws
    heavy = _heavy_after("import usblcal.cli\nusblcal.cli.build_parser()")
    assert not {"matplotlib", "pyproj", "scipy"} & set(heavy)


def test_boxin_modules_do_not_import_matplotlib():
    assert "matplotlib" not in _heavy_after("import usblcal.cli.boxin, usblcal.estimate.boxin")


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_resolves(package):
    mod = importlib.import_module(package)
    for name in mod.__all__:
        assert getattr(mod, name) is not None, f"{package}.{name}"
    assert set(mod.__all__) <= set(dir(mod))
    with pytest.raises(AttributeError, match="no attribute"):
        mod.no_such_name_here  # noqa: B018


def test_from_import_gives_the_defining_object():
    from usblcal import Calibration, calibrate
    from usblcal.api import calibrate as api_calibrate
    from usblcal.calibration import Calibration as defined
    from usblcal.estimate import BoxIn
    from usblcal.estimate.boxin import BoxIn as boxin_defined
    assert Calibration is defined and calibrate is api_calibrate and BoxIn is boxin_defined


@pytest.mark.parametrize("package", PACKAGES)
def test_no_export_is_shadowed_by_its_submodule(package):
    """Importing every submodule first (usblcal.align.ingest is also a function) still leaves
    each export the object its module defines, as eager imports did."""
    import pkgutil
    mod = importlib.import_module(package)
    for m in pkgutil.iter_modules(mod.__path__):
        if m.name != "__main__":            # (runs the command line)
            importlib.import_module(f"{package}.{m.name}")
    for name, where in getattr(mod, "_EXPORTS", {}).items():
        assert getattr(mod, name) is getattr(importlib.import_module(where, package), name), f"{package}.{name}"
    if package == "usblcal.align":
        from usblcal.align import ingest
        assert callable(ingest) and not isinstance(ingest, type(mod))


@pytest.mark.parametrize("package", PACKAGES)
def test_type_checking_imports_name_the_lazy_exports(package):
    """Each lazy package lists its exports twice: the run-time map ``_EXPORTS`` and an ``if
    TYPE_CHECKING:`` block of imports that gives mypy the real types. The two must agree, name
    for name and module for module, and cover ``__all__``."""
    import ast
    import inspect
    mod = importlib.import_module(package)
    tree = ast.parse(inspect.getsource(mod))
    typed: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom)
                typed.update({a.name: "." * imp.level + (imp.module or "") for a in imp.names})
    assert typed == mod._EXPORTS
    assert set(mod.__all__) - {"__version__"} == set(mod._EXPORTS)


# ------------------------------------------------- what one command's run imports (issue 14)
def _modules_after(code: str, names) -> list[str]:
    """Which of ``names`` (modules) a fresh interpreter holds after running ``code``."""
    probe = f"{code}\nimport sys\nprint('MODS:' + ','.join(m for m in {list(names)!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return [m for m in out.stdout.strip().splitlines()[-1].removeprefix("MODS:").split(",") if m]


def _run(argv: list[str]) -> str:
    return (f"import contextlib, io\nfrom usblcal.cli import main\nwith contextlib.redirect_stdout(io.StringIO()):\n"
            f"    try:\n        rc = main({argv!r})\n    except SystemExit as e:\n        rc = e.code\n"
            f"assert rc == 0, rc")


def _other_commands(mine: str | None) -> list[str]:
    from usblcal.cli import COMMANDS
    return [f"usblcal.cli.{m}" for m in COMMANDS if m != mine]


NOT_FOR_BOXIN = ("polars", "scipy", "matplotlib", "pyproj", "dask", "tqdm", "usblcal.estimate.line",
                 "usblcal.read.telegrams", "usblcal.design", "usblcal.geometry", "usblcal.correct.course",
                 "usblcal.report.html", "usblcal.report.figures")


@pytest.fixture(scope="module")
def boxin_files(tmp_path_factory):
    import numpy as np

    from usblcal.read.pings import write_pings
    from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings
    d = tmp_path_factory.mktemp("boxin")
    prof = layered_profile("strong", 600.0)
    sc = PingScenario([PingTransponder("T1", (0.0, 0.0, -500.0), 0.01)], radii_m=(0.0, 300.0), pings_per_circle=24)
    sim = simulate_pings(sc, prof, np.random.default_rng(4))
    pings, svp = write_pings(sim.pings, d / "pings.csv"), d / "svp.csv"
    prof.to_frame().write_csv(svp)
    return [str(pings), "--svp", str(svp), "--solve-turnaround"]


def test_a_boxin_run_imports_neither_scipy_figures_progress_bars_nor_other_commands(boxin_files, tmp_path):
    """`usblcal boxin` builds its own parser only (cli._commands), reads its plain CSV tables
    without polars (read._table) and tests the variance factor with usblcal._special: none of
    polars, scipy, matplotlib, pyproj, dask, tqdm (no terminal: no bar), the other commands'
    modules or the rooms they need is loaded, also with --json."""
    other = _other_commands("boxin")
    for extra in ([], ["--json", str(tmp_path / "r.json")]):
        got = _modules_after(_run(["boxin", *boxin_files, *extra]), [*NOT_FOR_BOXIN, *other])
        assert got == [], extra
    assert (tmp_path / "r.json").stat().st_size > 0


def test_help_and_version_import_no_command_module():
    other = _other_commands(None)
    assert _modules_after(_run(["--version"]), [*HEAVY, *other]) == []
    assert _modules_after(_run(["--help"]), [*HEAVY, *other]) == []
    assert _modules_after(_run(["boxin", "--help"]), [*NOT_FOR_BOXIN, *_other_commands("boxin")]) == []


def test_the_one_command_parser_is_the_full_parsers():
    """Built for one command, the parser gives the same ``usblcal --help`` (every command with
    its help line) and the same ``usblcal SUB --help`` and defaults as the parser of all."""
    from usblcal.cli import COMMANDS, build_parser
    from usblcal.cli._commands import TABLE
    full = build_parser()
    subs = full._subparsers._group_actions[0]
    assert [(a.dest, a.help) for a in subs._choices_actions] == [TABLE[m] for m in COMMANDS]
    assert build_parser([]).format_help() == full.format_help()
    for mod in COMMANDS:
        name = TABLE[mod][0]
        one = build_parser([mod])
        assert one.format_help() == full.format_help()
        mine = one._subparsers._group_actions[0].choices[name]
        theirs = subs.choices[name]
        assert mine.format_help() == theirs.format_help(), name
        def actions(p):
            return [(a.dest, a.option_strings, repr(a.default), a.required) for a in p._actions]
        assert actions(mine) == actions(theirs) and mine._defaults.keys() == theirs._defaults.keys(), name


@pytest.mark.parametrize("argv, mod", [(["boxin", "x"], "boxin"), (["-v", "boxin"], "boxin"),
                                       (["-q", "-v", "plan"], "plan"), (["--", "simulate-pings"], None),
                                       (["--help"], None), ([], None), (["bogus", "boxin"], None),
                                       (["convention-check"], "convention_check")])
def test_the_command_is_found_as_the_top_level_parser_finds_it(argv, mod):
    from usblcal.cli._commands import command_of
    assert command_of(argv) == mod


@pytest.mark.parametrize("argv", [["plan"], ["-v", "plan"], ["-q", "study"], ["--verb", "study", "--trials", "3"],
                                  ["-q", "-v", "demo", "--seed", "5"], ["--", "demo"], ["-v", "--", "plan"],
                                  ["-", "plan"], ["-5", "plan"], ["bogus"], [], ["plan", "--no-such-option"],
                                  ["-x", "plan"], ["--versio"], ["PLAN"]])
def test_the_one_command_parser_parses_as_the_full_parser(argv, capsys):
    """The command that command_of finds is the one argparse runs, and with its parser alone
    every command line gives what the full parser gives: the same arguments or the same error."""
    from usblcal.cli import build_parser
    from usblcal.cli._commands import command_of

    def outcome(parser):
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:
            return ("exit", e.code, capsys.readouterr())
        return ("args", {k: repr(v) for k, v in vars(args).items() if not k.startswith("_")}, capsys.readouterr())
    mod = command_of(argv)
    full = outcome(build_parser())
    assert outcome(build_parser([mod] if mod else [])) == full
    if full[0] == "args":
        assert mod is not None and full[1]["command"] == repr(build_parser([mod]).parse_args(argv).command)
