from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import minari
import numpy as np
import pytest

from bench import data
from bench.data import DataRequest


def test_collect_caches_as_minari_with_modes_in_infos(monkeypatch):
    request = DataRequest("toy-switching", "layout-0", 2, 30, 123)
    first = data.collect(request)
    assert data.is_cached(request) and len(first) == 2
    dataset = minari.load_dataset(request.dataset_id)
    episode = next(dataset.iterate_episodes())
    assert np.array_equal(episode.infos["mode"], first[0].modes)
    assert np.array_equal(episode.observations, first[0].observations)
    # A second request reads the cache: it rolls out nothing and returns what is on disk, so an
    # edit of the cached file shows.
    calls = []
    monkeypatch.setattr(data, "rollout", lambda *a, **kw: calls.append(a) or [])
    with h5py.File(data._dataset_dir(request) / "data" / "main_data.hdf5", "r+") as fh:
        fh["episode_1/observations"][0] = [7.0, -7.0]
        fh["episode_1/infos/mode"][0] = 1 - fh["episode_1/infos/mode"][0]
    again = data.collect(request)
    assert calls == [] and len(again) == 2
    assert again[1].observations[0].tolist() == [7.0, -7.0] and again[1].modes[0] != first[1].modes[0]
    np.testing.assert_array_equal(again[0].observations, first[0].observations)
    np.testing.assert_array_equal(again[1].observations[1:], first[1].observations[1:])
    np.testing.assert_array_equal(again[0].actions, first[0].actions)
    np.testing.assert_array_equal(again[0].rewards, first[0].rewards)
    # Another key (one more episode) is a dataset of its own, collected afresh.
    monkeypatch.undo()
    assert len(data.collect(DataRequest("toy-switching", "layout-0", 3, 30, 123))) == 3


def test_half_written_dataset_is_collected_again():
    request = DataRequest("toy-switching", "layout-1", 2, 30, 7)
    target = data._dataset_dir(request)
    (target / "data").mkdir(parents=True)
    (target / "data" / "metadata.json").write_text("{}")  # what a write killed mid-way leaves
    assert not data.is_cached(request)
    episodes = data.collect(request)
    assert len(episodes) == 2 and data.is_cached(request)
    assert len(list(minari.load_dataset(request.dataset_id).iterate_episodes())) == 2


def _damage(data_dir: Path, how: str) -> None:
    if how == "truncated-hdf5":
        hdf5 = data_dir / "main_data.hdf5"
        hdf5.write_bytes(hdf5.read_bytes()[: hdf5.stat().st_size // 2])
    elif how == "no-metadata":
        (data_dir / "metadata.json").unlink()
    else:
        (data_dir / "metadata.json").write_text('{"dataset_id": ')


@pytest.mark.parametrize("seed, how", [(50, "truncated-hdf5"), (51, "no-metadata"), (52, "mangled-metadata")])
def test_a_corrupt_cached_dataset_is_moved_aside_and_collected_again(capsys, seed, how):
    request = DataRequest("toy-switching", "layout-1", 2, 20, seed)
    first = data.collect(request)
    target = data._dataset_dir(request)
    _damage(target / "data", how)
    with pytest.raises((OSError, ValueError)):  # the damage is real: Minari cannot read it
        data._read(request)
    capsys.readouterr()
    again = data.collect(request)
    for a, b in zip(first, again, strict=True):  # the collection is seeded: the same episodes
        np.testing.assert_array_equal(a.observations, b.observations)
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.modes, b.modes)
    (moved,) = target.parent.glob(f"{target.name}.corrupt-*")  # kept beside it, not deleted
    assert (moved / "data").is_dir() and data.is_cached(request)
    (line,) = capsys.readouterr().err.splitlines()
    assert request.dataset_id in line and str(moved) in line
    (note,) = data.repairs([request])
    assert note["dataset"] == request.dataset_id and note["moved_to"] == str(moved) and note["error"]
    assert data.repairs([DataRequest("toy-switching", "layout-1", 2, 20, 99)]) == []
    # Repaired: the next request reads the new copy, quietly.
    assert len(data.collect(request)) == 2 and capsys.readouterr().err == ""
    assert len(data.repairs([request])) == 1 and len(list(target.parent.glob(f"{target.name}.corrupt-*"))) == 1


# Each process logs its pid when it rolls a dataset out (slowly, so the others ask meanwhile),
# waits until all have started, then prints a digest of the episodes it got.
_COLLECT = """
import hashlib, os, sys, time
import numpy as np
from bench import data

real = data.rollout
def logged_rollout(env, variant, *args):
    with open(os.path.join(os.environ["LOG"], variant), "a") as fh:
        fh.write(f"{os.getpid()}\\n")
    time.sleep(1.0)
    return real(env, variant, *args)
data.rollout = logged_rollout
sync = os.environ["SYNC"]
open(os.path.join(sync, str(os.getpid())), "w").close()
while len(os.listdir(sync)) < int(os.environ["N"]):
    time.sleep(0.01)
digest = hashlib.sha256()
for ep in data.collect(data.DataRequest("toy-switching", sys.argv[1], 2, 20, 60)):
    for array in (ep.observations, ep.actions, ep.modes):
        digest.update(np.ascontiguousarray(array).tobytes())
print(digest.hexdigest())
"""


def test_concurrent_processes_collect_a_dataset_once(tmp_path):
    log, sync = tmp_path / "log", tmp_path / "sync"
    log.mkdir()
    sync.mkdir()
    variants = ["layout-0", "layout-0", "layout-1"]  # two ask for one dataset; one for another at once
    env = {**os.environ, "MODEBENCH_DATA": str(tmp_path / "data"), "LOG": str(log), "SYNC": str(sync),
           "N": str(len(variants))}
    procs = [subprocess.Popen([sys.executable, "-c", _COLLECT, v], env=env, cwd=Path(__file__).parents[1],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for v in variants]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], [err for _, err in outs]
    assert len((log / "layout-0").read_text().split()) == 1  # collected once, read once from the cache
    assert len((log / "layout-1").read_text().split()) == 1
    assert outs[0][0] == outs[1][0] and outs[0][0] != outs[2][0]


def test_a_run_on_a_repaired_dataset_says_so_in_its_record(capsys):
    from bench import protocol
    from bench.harness import make_specs, run_one

    (spec,) = make_specs(["random"], ["toy-switching"], [31], "smoke")
    assert run_one(spec).status == "ok" and "data_repairs" not in run_one(spec).info
    request = protocol.data_requests(spec.env, spec.protocol)["test"][0]
    _damage(data._dataset_dir(request) / "data", "truncated-hdf5")
    record = run_one(spec)
    assert record.status == "ok", record.error
    (note,) = record.info["data_repairs"]
    assert note["dataset"] == request.dataset_id and ".corrupt-" in note["moved_to"]
