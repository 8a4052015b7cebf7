"""``check --cluster``: the same cases on a Dask distributed cluster (a local one here),
gathered into the same JSON and report; dead workers and runaway shaders fail their case."""

import json

import pytest

from phongref.validate import workers
from test_faults import _cases, _endless_frag, _scenes, run

CLUSTER = "local:2"


def test_a_cluster_run_gives_the_same_cases_as_one_process(tmp_path, capsys):
    scenes = _scenes(tmp_path, 10, 100, 1000)
    code, alone, err = run(capsys, "check", *scenes, "--json")
    assert code == 0, err
    code, spread, err = run(capsys, "check", *scenes, "--json", "--cluster", CLUSTER,
                            "--report", tmp_path / "report")
    assert code == 0 and "Traceback" not in err, err
    keep = ("scene", "shading", "covered", "coverage_mismatch", "max_abs", "nfail", "passed")
    assert [{k: c[k] for k in keep} for c in _cases(spread)] == [{k: c[k] for k in keep} for c in _cases(alone)]
    assert (tmp_path / "report" / "index.html").read_text().count('<section class="case') == 3


def test_a_case_that_fails_fails_on_the_cluster_too(tmp_path, capsys):
    scenes = _scenes(tmp_path, 10, 10)
    code, out, err = run(capsys, "check", *scenes, "--json", "--cluster", CLUSTER,
                         "--threshold", "1e-12", "--relative", "0")
    assert code == 1, err
    assert [c["passed"] for c in _cases(out)] == [False, False]


def test_a_worker_killed_on_the_cluster_fails_its_case_and_the_batch_goes_on(tmp_path, capsys, monkeypatch):
    scenes = _scenes(tmp_path, 10, 10, 10)
    monkeypatch.setenv(workers.FAULT_ENV, "kill:2")  # the workers inherit it: case 2's kills itself
    code, out, err = run(capsys, "check", *scenes, "--json", "--cluster", CLUSTER)
    assert code == 1 and "Traceback" not in err, err
    first, second, third = _cases(out)
    assert first["passed"] and third["passed"]
    assert second["reasons"] == ["worker died: the cluster lost the worker running it (KilledWorker)"]


def test_an_endless_shader_times_out_on_the_cluster_and_the_batch_goes_on(tmp_path, capsys):
    frag = _endless_frag(tmp_path)
    scenes = _scenes(tmp_path, 10, 100, 10)  # only the second scene's exponent enters the loop
    scenes[1].write_text(scenes[1].read_text().replace("24", "96"))
    code, out, err = run(capsys, "check", *scenes, "--frag", frag, "--timeout", "3", "--json", "--cluster", CLUSTER)
    assert code == 1 and "Traceback" not in err, err
    first, second, third = _cases(out)
    assert first["passed"] and third["passed"]
    reason, = second["reasons"]
    assert reason.startswith("timed out: the GPU work took more than 3 s (--timeout)")


@pytest.mark.parametrize("argv, message", [
    (["--cluster", "local:0"], "--cluster: expected local:N with N >= 1 worker processes, got 'local:0'"),
    (["--cluster", "somewhere"], "--cluster: expected a scheduler address such as tcp://host:8786, or local:N"),
    (["--cluster", "local:2", "--jobs", "2"], "--cluster: the cluster's workers replace --jobs; give one of them"),
    (["--cluster", "tcp://127.0.0.1:9"], "--cluster: cannot reach the scheduler at tcp://127.0.0.1:9"),
])
def test_a_bad_cluster_is_one_line_and_exit_2(argv, message, tmp_path, capsys):
    code, out, err = run(capsys, "check", *_scenes(tmp_path, 10), *argv)
    assert code == 2 and err.count("\n") == 1 and message in err, err
