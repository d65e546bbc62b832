from __future__ import annotations

import minari
import numpy as np

from bench import data


def test_collect_caches_as_minari_with_modes_in_infos():
    first = data.collect("toy-switching", "layout-0", 2, 30, 123)
    assert data.is_cached("toy-switching", "layout-0", 2, 30, 123)
    again = data.collect("toy-switching", "layout-0", 2, 30, 123)
    for a, b in zip(first, again):
        assert np.array_equal(a.observations, b.observations) and np.array_equal(a.modes, b.modes)
    dataset = minari.load_dataset(data.dataset_id("toy-switching", "layout-0", 2, 30, 123))
    episode = next(dataset.iterate_episodes())
    assert np.array_equal(episode.infos["mode"], first[0].modes)


def test_half_written_dataset_is_collected_again():
    did, target = data._dataset_dir("toy-switching", "layout-1", 2, 30, 7)
    (target / "data").mkdir(parents=True)
    (target / "data" / "metadata.json").write_text("{}")  # what a write killed mid-way leaves
    assert not data.is_cached("toy-switching", "layout-1", 2, 30, 7)
    episodes = data.collect("toy-switching", "layout-1", 2, 30, 7)
    assert len(episodes) == 2 and data.is_cached("toy-switching", "layout-1", 2, 30, 7)
    assert len(list(minari.load_dataset(did).iterate_episodes())) == 2
