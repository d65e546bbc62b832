"""An example ModeBench plugin: the method ``kmeans`` and the env ``corridor``.

``bench`` calls these functions through the entry points of this package's pyproject when it
first loads its registries; each registers its specs with the suite's ``register``.
"""

from __future__ import annotations


def register_methods() -> None:
    from bench.specs import MethodSpec
    from methods import register

    register(MethodSpec("kmeans", "modebench_kmeans.kmeans:KMeansModes",
                        description="example plugin: k-means on standardised [o, a, o' - o], one label a step"))


def register_envs() -> None:
    from bench.specs import EnvSpec, budgets
    from envs import register

    register(EnvSpec(
        id="corridor",
        gym_id="modebench_kmeans/Corridor-v0",
        entry_point="modebench_kmeans.corridor:CorridorEnv",
        mode_names=("slow", "fast"),
        offline_variants={"layout-0": {"layout_seed": 0}, "layout-1": {"layout_seed": 1}},
        active_variant=("active-100", {"layout_seed": 100}),
        behaviour_policy="modebench_kmeans.corridor:behaviour_policy",
        # what differs from bench.specs.DEFAULT_BUDGETS; no control=True: no control task
        profiles=budgets(smoke={"offline_episodes": 2, "active_episodes": 1, "test_episodes": 2},
                         quick={"offline_episodes": 10, "active_episodes": 2, "test_episodes": 5},
                         paper={"offline_episodes": 50, "active_episodes": 3, "test_episodes": 20}),
        description="example plugin: a 1-D corridor whose right part moves five times faster",
    ))
