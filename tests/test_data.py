from __future__ import annotations

import h5py
import minari
import numpy as np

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
