"""source.mix: one build from the procedural and scene3d sources, each task's items shared out by weight."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from datagen.cli import main
from datagen.pipeline import build
from datagen.pipeline.source_mix import parse_mix
from slotnet.config import load_config
from slotnet.shardio import iter_tar_samples
from tests.helpers.paths import DATAGEN_DEFAULTS

TASK = "egg in egg carton"
SMALL = ["num_sources=6", "per_slot=1", "slots_per_source=1", "source.size=64", "canvas.size=64",
         "shards.max_samples=3", "splits.val=0.2", "splits.test=0.2"]
CAMERA_FRAME = {"scale": [1.0, 1.0], "fill": None, "rotation_deg": 0.0, "margin": 0.0, "video_fraction": 0.0,
                "clutter_copies": [0, 0], "clutter_placements": [0, 0]}
MIX = [{"backend": "procedural", "weight": 2.0},
       {"backend": "scene3d", "weight": 1.0, "scene3d_fill": [0.3, 0.9], "canvas": CAMERA_FRAME}]


def mix_override(entries: list[dict[str, Any]]) -> str:
    return "source.mix=" + json.dumps(entries)


def cfg(*extra: str):
    return load_config(DATAGEN_DEFAULTS, None, [*SMALL, *extra])


def run(out: Path, *extra: str, **kw: Any) -> dict[str, Any]:
    result = build(cfg(mix_override(MIX), *extra), [TASK], out, log=lambda m: None, progress=False, **kw)
    return result.manifest


def shard_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.glob("*.tar"))}


def metas(out: Path) -> dict[str, dict[str, Any]]:
    return {s["__key__"]: json.loads(s["json"]) for p in sorted(out.glob("*.tar")) for s in iter_tar_samples(p)}


def test_quotas_are_the_largest_remainders_and_each_task_gets_exactly_them() -> None:
    mix = parse_mix(cfg(mix_override(MIX)))
    assert mix is not None and mix.names == ["procedural", "scene3d"]
    # 6 * 2/3 = 4, 6 * 1/3 = 2; 10 * 2/3 = 6.67 -> 7, 3.33 -> 3; 1 item: the larger remainder (0.67) wins
    assert mix.quotas(6) == [4, 2] and mix.quotas(10) == [7, 3] and mix.quotas(1) == [1, 0]
    even = parse_mix(cfg(mix_override([{"backend": "procedural", "weight": 0.85}, {"backend": "scene3d", "weight": 0.15}])))
    assert even is not None and even.quotas(10) == [9, 1]  # 8.5 / 1.5: equal remainders, the earlier entry
    assert even.quotas(40) == [34, 6] and even.quotas(20) == [17, 3]
    # an entry without a weight takes source.mix_entry's (1.0): equal shares
    equal = parse_mix(cfg(mix_override([{"backend": "procedural"}, {"backend": "scene3d"}])))
    assert equal is not None and [e.weight for e in equal.entries] == [1.0, 1.0] and equal.quotas(6) == [3, 3]
    for task in (TASK, "cup on coaster"):
        backends = mix.assign(0, task, 30)
        assert backends.count("procedural") == 20 and backends.count("scene3d") == 10
        assert backends == mix.assign(0, task, 30)  # a function of (seed, task, item)
    assert mix.assign(0, TASK, 30) != mix.assign(1, TASK, 30)  # the seed picks which items


def test_a_mixed_build_is_byte_identical_for_one_seed_and_any_workers_and_names_each_source(tmp_path: Path) -> None:
    manifest = run(tmp_path / "a")
    run(tmp_path / "b")
    run(tmp_path / "w2", "workers=2")
    a = shard_bytes(tmp_path / "a")
    assert a and a == shard_bytes(tmp_path / "b") == shard_bytes(tmp_path / "w2")
    assert json.loads((tmp_path / "a" / "manifest.json").read_text())["shards"] == \
        json.loads((tmp_path / "w2" / "manifest.json").read_text())["shards"]
    # 6 items: 4 procedural, 2 scene3d (one slot each); the manifest counts the realised share
    assert manifest["backends"]["source"]["name"] == "procedural+scene3d"
    assert manifest["source_backends"] == {"procedural": {"sources": 4, "triplets": 4},
                                           "scene3d": {"sources": 2, "triplets": 2}}
    samples = metas(tmp_path / "a")
    assert len(samples) == 6
    for key, meta in samples.items():
        scene3d = "_3d_" in key
        assert meta["backends"]["source"] == ("scene3d" if scene3d else "procedural")
        # the scene3d entry's canvas keys reach its items only: the frame is taken as it is
        assert (meta["transform"]["scale"] == 1.0 and meta["transform"]["rotation_deg"] == 0.0) == scene3d
        if scene3d:
            assert meta["source_params"]["renderer"] == "scene3d" and meta["source_params"]["framing"] is not None
    items = sorted(int(k.split("_")[-3]) for k in samples)
    assert items == list(range(6))  # every item once, from one source


def test_a_mixed_build_resumes_to_the_same_bytes(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run(out)
    reference = shard_bytes(out)
    first = sorted(reference)[0]
    (out / first).unlink()
    (out / "manifest.json").unlink()
    run(out)
    assert shard_bytes(out) == reference


def test_a_one_entry_mix_gives_the_bytes_of_the_single_backend_form(tmp_path: Path) -> None:
    single = build(cfg("source.backend=procedural"), [TASK], tmp_path / "single", log=lambda m: None, progress=False)
    mixed = build(cfg(mix_override([{"backend": "procedural", "weight": 1.0}])), [TASK], tmp_path / "mix",
                  log=lambda m: None, progress=False)
    assert single.manifest is not None and mixed.manifest is not None
    assert shard_bytes(tmp_path / "single") == shard_bytes(tmp_path / "mix")
    assert single.manifest["source_backends"] == {"procedural": {"sources": 6, "triplets": 6}}


@pytest.mark.parametrize("entries, extra, message", [
    ([{"backend": "procedral", "weight": 1}], [], "source.mix[0].backend must be one of 'procedural', 'scene3d', got 'procedral'"),
    ([{"backend": "procedural", "weight": 1}, {"backend": "scene3d", "weight": 0}], [],
     "source.mix[1].weight must be in (0, inf], got 0"),
    ([{"backend": "procedural", "weight": -0.5}], [], "source.mix[0].weight must be in (0, inf], got -0.5"),
    ([{"weight": 1}], [], "source.mix[0].backend is missing"),
    ([{"backend": "coco", "weight": 1}], [], "source.mix[0].backend 'coco' has a fixed list of images"),
    ([{"backend": "procedural", "weight": 1}, {"backend": "procedural", "weight": 1}], [], "source.mix[1].backend 'procedural' is already"),
    ([{"backend": "scene3d", "weight": 1, "scene3d_fil": [0.3, 0.9]}], [], "source.mix[0].scene3d_fil is not a key of a mix entry"),
    ([{"backend": "scene3d", "weight": 1, "canvas": {"size": 128}}], [], "source.mix[0].canvas.size is not a canvas key"),
    ([{"backend": "scene3d", "weight": 1, "scene3d_fill": [0.9, 0.3]}], [], "source.mix[0] (scene3d): source.scene3d_fill must be"),
    ([{"backend": "procedural", "weight": 1}], ["source.backend=procedural"], "source.backend must be auto when source.mix is set"),
])
def test_a_bad_mix_is_one_line_naming_the_field_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                            entries: list[dict[str, Any]], extra: list[str], message: str) -> None:
    code = main(["build", "--task", TASK, "--out", str(tmp_path / "out"), *SMALL, mix_override(entries), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").glob("*.tar"))


def test_two_ranks_build_disjoint_slices_whose_union_is_the_one_process_build(tmp_path: Path) -> None:
    import threading

    run(tmp_path / "one")
    two = tmp_path / "two"
    rank1: dict[str, Any] = {}
    thread = threading.Thread(target=lambda: rank1.update(result=build(
        cfg(mix_override(MIX)), [TASK], two, log=lambda m: None, progress=False, rank_world=(1, 2))))
    thread.start()
    manifest = run(two, rank_world=(0, 2))
    thread.join(timeout=120)
    assert rank1["result"].written > 0 and {s["rank"] for s in manifest["shards"]} == {0, 1}
    assert metas(tmp_path / "one") == metas(two)
    assert manifest["source_backends"] == json.loads((tmp_path / "one" / "manifest.json").read_text())["source_backends"]


def test_datagen_backends_shows_the_mix(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["backends", mix_override(MIX)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "source: mix -> procedural 67 %, scene3d 33 % of each task's 8 sources (source.mix)"
    assert any(line.startswith("removal: auto -> oracle (source procedural+scene3d") for line in lines)
