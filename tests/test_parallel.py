"""The task engine (usblcal._parallel): serial, local processes and a Dask cluster give the
same results in the same order; the study on a Dask LocalCluster equals the serial study."""

from __future__ import annotations

import numpy as np
import pytest

from usblcal._parallel import chunks, run_tasks, task_chunks
from usblcal.design.study import StudyConfig, run_study


def _square(x):
    return x * x


def _fail_on_three(x):
    if x == 3:
        raise ValueError("three")
    return x


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as c:
        yield c


def test_chunks_cover_every_index_once():
    for n, w in ((1, 1), (7, 2), (100, 3), (1000, 2)):
        parts = task_chunks(n, w)
        assert [i for p in parts for i in p] == list(range(n))
        assert max(len(p) for p in parts) <= 25
    assert chunks(5, 2) == [[0, 1], [2, 3], [4]]


def test_serial_and_processes_ordered_with_progress():
    seen = []
    assert run_tasks(_square, range(9), workers=1, progress=seen.append) == [i * i for i in range(9)]
    assert sum(seen) == 9
    seen.clear()
    assert run_tasks(_square, range(9), workers=2, progress=seen.append, weights=[2] * 9) == [i * i for i in range(9)]
    assert sum(seen) == 18


def test_a_failing_task_raises_or_is_captured():
    with pytest.raises(ValueError, match="three"):
        run_tasks(_fail_on_three, range(5))
    out = run_tasks(_fail_on_three, range(5), workers=2, on_error=lambda i, exc: f"task {i}: {exc}")
    assert out == [0, 1, 2, "task 3: three", 4]


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="workers"):
        run_tasks(_square, range(3), workers=0)
    with pytest.raises(ValueError, match="weights"):
        run_tasks(_square, range(3), weights=[1])


def test_dask_cluster_same_results_and_order(cluster):
    out = run_tasks(_fail_on_three, range(6), scheduler=cluster.scheduler_address,
                    on_error=lambda i, exc: f"task {i}: {exc}")
    assert out == [0, 1, 2, "task 3: three", 4, 5]


def test_study_on_dask_equals_serial_and_processes(cluster):
    cfg = StudyConfig(n_lines=2)
    serial = run_study(cfg, 5, workers=1, crb=False)
    seen = []
    dask = run_study(cfg, 5, crb=False, scheduler=cluster.scheduler_address, progress=seen.append)
    procs = run_study(cfg, 5, workers=2, crb=False)
    assert sum(seen) == 5
    for m in serial.estimates:
        np.testing.assert_array_equal(serial.estimates[m], dask.estimates[m])
        np.testing.assert_array_equal(serial.sigma[m], dask.sigma[m])
        np.testing.assert_array_equal(serial.estimates[m], procs.estimates[m])


def test_study_cli_scheduler(cluster, tmp_path, capsys):
    import json

    from usblcal.cli import main
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["study", "--variation", "lines", "--trials", "3", "--workers", "1", "--json", str(a)]) == 0
    assert main(["study", "--variation", "lines", "--trials", "3", "--scheduler", cluster.scheduler_address,
                 "--json", str(b)]) == 0
    out = capsys.readouterr().out
    assert "on the Dask cluster at" in out
    ra, rb = json.loads(a.read_text()), json.loads(b.read_text())
    assert [v["rows"] for v in ra.values()] == [v["rows"] for v in rb.values()]


def test_scheduler_and_workers_exclude_each_other(capsys):
    from usblcal.cli import main
    with pytest.raises(SystemExit):
        main(["study", "--trials", "3", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"])
    assert "not allowed with" in capsys.readouterr().err


def test_the_command_line_does_not_import_dask(tmp_path):
    import subprocess
    import sys
    code = ("import sys\nfrom usblcal.cli import build_parser, main\nbuild_parser()\n"
            "assert main(['study', '--variation', 'lines', '--trials', '2', '--workers', '1', '-q']) == 0\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_no_dask_gives_a_clear_error(monkeypatch, capsys):
    import builtins

    from usblcal.cli import main
    real = builtins.__import__

    def no_dask(name, *a, **k):
        if name.split(".")[0] in ("dask", "distributed"):
            raise ImportError(name)
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_dask)
    assert main(["study", "--trials", "2", "--scheduler", "tcp://127.0.0.1:8786"]) == 2
    assert "usblcal[dask]" in capsys.readouterr().err


def _die_on_two(x):
    if x == 2:
        import os
        os._exit(13)        # the worker process dies (as on a segfault)
    return x


@pytest.mark.slow
def test_a_worker_that_dies_fails_only_its_task():
    out = run_tasks(_die_on_two, range(6), workers=2, on_error=lambda i, exc: f"task {i}: {type(exc).__name__}")
    assert out == [0, 1, "task 2: BrokenProcessPool", 3, 4, 5]
    from concurrent.futures.process import BrokenProcessPool
    with pytest.raises(BrokenProcessPool):
        run_tasks(_die_on_two, range(4), workers=2)
