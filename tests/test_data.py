from __future__ import annotations

import minari
import numpy as np

from bench import data
from bench.data import DataRequest


def test_collect_caches_as_minari_with_modes_in_infos():
    request = DataRequest("toy-switching", "layout-0", 2, 30, 123)
    first = data.collect(request)
    assert data.is_cached(request)
    again = data.collect(request)
    for a, b in zip(first, again):
        assert np.array_equal(a.observations, b.observations) and np.array_equal(a.modes, b.modes)
    dataset = minari.load_dataset(request.dataset_id)
    episode = next(dataset.iterate_episodes())
    assert np.array_equal(episode.infos["mode"], first[0].modes)


def test_half_written_dataset_is_collected_again():
    request = DataRequest("toy-switching", "layout-1", 2, 30, 7)
    target = data._dataset_dir(request)
    (target / "data").mkdir(parents=True)
    (target / "data" / "metadata.json").write_text("{}")  # what a write killed mid-way leaves
    assert not data.is_cached(request)
    episodes = data.collect(request)
    assert len(episodes) == 2 and data.is_cached(request)
    assert len(list(minari.load_dataset(request.dataset_id).iterate_episodes())) == 2
