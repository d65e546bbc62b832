"""The ``ray`` executor on a local Ray instance: the same runs and numbers as the local executor,
and failures inside a worker become ``failed`` records. Skipped when ray is not installed."""

from __future__ import annotations

import dataclasses
import os

import pytest

ray = pytest.importorskip("ray")

from bench import executors  # noqa: E402
from bench.harness import make_specs, prepare_data  # noqa: E402

pytestmark = [pytest.mark.xdist_group("ray"), pytest.mark.ray]  # one Ray instance, on one xdist worker

TIMING = ("fit_time_s", "predict_time_s", "learn_time_s")


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _numbers(record) -> dict[str, float]:
    return {k: v for k, v in record.metrics.items() if k not in TIMING}


def test_ray_matches_the_local_executor(local_ray):
    specs = make_specs(["oracle", "random", "hmm"], ["toy-switching"], [0, 1], "smoke")
    prepare_data(specs)  # as `bench run` does: workers only read the cache
    local = {r.run_id: r for r in executors.execute(specs, "local", workers=1)}
    remote = {r.run_id: r for r in executors.execute(specs, "ray", workers=2)}
    assert set(remote) == set(local) == {s.run_id for s in specs}
    for run_id, record in remote.items():
        assert record.status == "ok", record.error
        assert _numbers(record) == _numbers(local[run_id]), run_id
        assert record.params == local[run_id].params and record.settings == local[run_id].settings


def test_a_run_raising_inside_a_worker_is_a_failed_record(local_ray):
    good = make_specs(["random"], ["toy-switching"], [0], "smoke")[0]
    # Past resolve's validation, so the method itself raises in the worker's fit.
    bad = dataclasses.replace(good, params={**good.params, "stickiness": 1.5})
    prepare_data([good])
    records = {r.run_id: r for r in executors.run_ray([[good], [bad]], 2)}
    assert records[good.run_id].status == "ok"
    assert records[bad.run_id].status == "failed" and "stickiness" in records[bad.run_id].error


def test_a_worker_dying_is_a_failed_record_and_the_matrix_goes_on(local_ray, monkeypatch):
    spec = make_specs(["oracle"], ["toy-switching"], [0], "smoke")[0]
    # The remote function is pickled from executors.run_block; this one kills its worker process.
    monkeypatch.setattr(executors, "run_block", lambda specs: os._exit(1))
    (record,) = list(executors.run_ray([[spec]], 2))
    assert record.run_id == spec.run_id and record.status == "failed"
    assert "died" in record.error.lower() or "crash" in record.error.lower(), record.error
