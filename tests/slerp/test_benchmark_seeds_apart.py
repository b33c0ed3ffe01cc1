"""The recipe's scene3d training scenes never are `slerp benchmark` scenes: their seeds are derived apart."""
from __future__ import annotations

from pathlib import Path

from datagen.pipeline.planning import source_seed
from datagen.pipeline.source_mix import parse_mix
from datagen.sources.scene3d import Scene3DSource
from datagen.tasks import all_tasks
from slerp.benchmark import SETTINGS
from slotnet.config import load_config
from slotnet.seeding import derive_seed

ROOT = Path(__file__).resolve().parents[2]
# the base seeds of the benchmark figures reported for the project (and the tuning bases of the docs)
# (every multiple of 500 up to 35000 holds the later tuning and report seeds: 1000-3000, 8000, 9000, 12000-34000)
REPORTED_BASES = (*range(0, 35000, 500), *range(17000, 18000))
SCENES_PER_SETTING = 40


def _training_scene_seeds(config: Path) -> set[int]:
    """The seed of every scene3d item the recipe's datagen config builds (train, val and test)."""
    cfg = load_config(ROOT / "datagen" / "defaults.yaml", config, [])
    mix = parse_mix(cfg)
    assert mix is not None and "scene3d" in mix.names
    source = Scene3DSource(mix.entry("scene3d").cfg)
    seeds = set()
    for task in all_tasks():
        backends = mix.assign(int(cfg.seed), task.name, int(cfg.num_sources))
        for index, backend in enumerate(backends):
            if backend == "scene3d":
                sid = source.source_id(task.name, index)
                seeds.add(source_seed(cfg, task.name, sid))
    return seeds


def test_no_recipe_scene3d_item_has_the_seed_of_a_benchmark_scene() -> None:
    training = _training_scene_seeds(ROOT / "configs" / "datagen_cpu_tiny.yaml")
    assert len(training) > 400  # every item its own scene
    benchmark = {derive_seed(base, "slerp-benchmark", setting, k)
                 for base in REPORTED_BASES for setting in SETTINGS for k in range(SCENES_PER_SETTING)}
    assert not training & benchmark
