"""Foundation: layered configs, backend registries, triplet encode/decode, image I/O errors."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from slotnet.config import config_hash, load_config, save_config
from slotnet.errors import SampleError, UserError
from slotnet.imageio import gray_difference, read_image, read_mask
from slotnet.registry import BackendRegistry
from slotnet.triplets import check_key, decode_triplet, encode_triplet, resolve_shards, slugify

DEFAULTS = {
    "seed": 0,
    "lr": 1e-5,
    "name": "run",
    "flag": False,
    "parts": ["a", "b"],
    "model": None,
    "canvas": {"size": 1024, "scale": [0.3, 0.6]},
}


def test_overrides_are_typed_and_layered(tmp_path: Path) -> None:
    user = tmp_path / "u.yaml"
    user.write_text("canvas:\n  size: 512\nname: from_yaml\n")
    cfg = load_config(DEFAULTS, user, ["canvas.size=256", "lr=3", "flag=true", "name=007", "model=some/id", "parts=[x]"])
    assert cfg.canvas.size == 256 and cfg.canvas.scale == [0.3, 0.6]
    assert cfg.lr == 3.0 and isinstance(cfg.lr, float)
    assert cfg.flag is True
    assert cfg.name == "007"  # str keys keep the user's text, not YAML's int
    assert cfg.model == "some/id" and cfg.parts == ["x"]
    assert DEFAULTS["canvas"]["size"] == 1024  # defaults are not mutated


@pytest.mark.parametrize(
    "override, needle",
    [
        ("canvas.sise=3", "did you mean canvas.size"),
        ("canvas.size=big", "canvas.size must be int"),
        ("flag=3", "flag must be bool"),
        ("seed=1.5", "seed must be int"),
        ("nokey", "key=value"),
    ],
)
def test_bad_overrides_name_the_key(override: str, needle: str) -> None:
    with pytest.raises(UserError) as err:
        load_config(DEFAULTS, None, [override])
    assert needle in str(err.value)


def test_bad_yaml_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1,\n")
    with pytest.raises(UserError, match="bad.yaml"):
        load_config(DEFAULTS, bad)
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("canvas:\n  colour: red\n")
    with pytest.raises(UserError, match="unknown.yaml.*canvas.colour"):
        load_config(DEFAULTS, unknown)


def test_config_hash_ignores_key_order_and_round_trips(tmp_path: Path) -> None:
    a = load_config(DEFAULTS)
    b = load_config(dict(reversed(list(DEFAULTS.items()))))
    assert config_hash(a) == config_hash(b)
    assert config_hash(a) != config_hash(load_config(DEFAULTS, None, ["seed=1"]))
    save_config(a, tmp_path / "cfg.yaml")
    assert config_hash(load_config(tmp_path / "cfg.yaml")) == config_hash(a)


class _Fast:
    name, priority, auto = "fast", 100, True

    @classmethod
    def available(cls, cfg, context):  # type: ignore[no-untyped-def]
        return (cfg.get("model") is not None, "model is not set" if cfg.get("model") is None else "model set")

    def __init__(self, cfg) -> None:  # type: ignore[no-untyped-def]
        self.cfg = cfg


class _Slow(_Fast):
    name, priority = "slow", 10

    @classmethod
    def available(cls, cfg, context):  # type: ignore[no-untyped-def]
        return True, "always"


def test_registry_auto_prefers_available_high_priority(monkeypatch: pytest.MonkeyPatch) -> None:
    import types, sys

    for mod_name, cls in (("_fake_fast", _Fast), ("_fake_slow", _Slow)):
        module = types.ModuleType(mod_name)
        module.BACKEND = cls  # type: ignore[attr-defined]
        monkeypatch.setitem(sys.modules, mod_name, module)
    reg = BackendRegistry("removal", {"fast": "_fake_fast", "slow": "_fake_slow", "broken": "_no_such_module_x"})
    name, reason = reg.resolve("auto", {"model": None})
    assert name == "slow" and "fast unavailable: model is not set" in reason
    assert reg.resolve("auto", {"model": "m"})[0] == "fast"
    with pytest.raises(UserError, match="removal.backend=fast cannot run here: model is not set"):
        reg.resolve("fast", {"model": None})
    with pytest.raises(UserError, match="did you mean fast"):
        reg.resolve("fsat", {})
    broken = reg.status("broken", {})
    assert not broken.available and "cannot import" in broken.reason


def _triplet(h: int = 24, w: int = 32) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    yy, xx = np.mgrid[0:h, 0:w]
    start = np.stack([yy * 8, xx * 6, np.full_like(xx, 90)], -1).astype(np.uint8)  # smooth: JPEG keeps it
    end = start.copy()
    end[4:10, 5:12] = 255
    slot = np.zeros((h, w), bool)
    slot[3:11, 4:13] = True
    obj = np.zeros((h, w), bool)
    obj[4:10, 5:12] = True
    return start, end, slot, obj


def test_triplet_round_trip_is_exact_for_masks() -> None:
    start, end, slot, obj = _triplet()
    sample = encode_triplet("egg_in_egg_carton_0001_s00_a000", start, end, slot, obj, {"task": "egg in egg carton"})
    trip = decode_triplet(sample)
    assert trip.slot_mask.dtype == bool and np.array_equal(trip.slot_mask, slot)
    assert np.array_equal(trip.object_mask, obj)
    assert trip.task == "egg in egg carton"
    assert np.abs(trip.start.astype(int) - start).mean() < 3  # JPEG q95


def test_decode_errors_name_key_and_field() -> None:
    start, end, slot, obj = _triplet()
    sample = encode_triplet("k_1", start, end, slot, obj, {})
    bad = dict(sample, **{"start.jpg": b"\xff\xd8 not a jpeg"})
    with pytest.raises(SampleError, match="k_1 field start.jpg"):
        decode_triplet(bad, origin="train-000-000000.tar")
    missing = {k: v for k, v in sample.items() if k != "mask.png"}
    with pytest.raises(SampleError, match="missing field mask.png"):
        decode_triplet(missing)
    small = encode_triplet("k_2", start[:8, :8], end[:8, :8], slot[:8, :8], None, {})
    wrong = dict(sample, **{"mask.png": small["mask.png"]})
    with pytest.raises(SampleError, match="mask is 8x8, image is 32x24"):
        decode_triplet(wrong)


def test_keys_never_contain_dots() -> None:
    assert slugify("Egg in egg-carton (v1.2)") == "egg_in_egg_carton_v1_2"
    with pytest.raises(ValueError):
        check_key("a.b")


def test_image_errors_name_the_file(tmp_path: Path) -> None:
    (tmp_path / "corrupt.jpg").write_bytes(b"garbage")
    with pytest.raises(UserError, match="corrupt.jpg"):
        read_image(tmp_path / "corrupt.jpg")
    with pytest.raises(UserError, match="missing.png does not exist"):
        read_mask(tmp_path / "missing.png")
    a = np.zeros((4, 4, 3), np.uint8)
    b = np.full((4, 4, 3), 100, np.uint8)
    assert (gray_difference(a, b) == 100).all()
    with pytest.raises(UserError, match="start is 4x4 but end is 5x4"):
        gray_difference(a, np.zeros((4, 5, 3), np.uint8))


def test_resolve_shards_from_manifest_and_glob(tmp_path: Path) -> None:
    for name in ("train-000-000000.tar", "val-000-000000.tar"):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "manifest.json").write_text(json.dumps({"shards": [
        {"name": "val-000-000000.tar", "split": "val", "count": 1},
        {"name": "train-000-000000.tar", "split": "train", "count": 1},
    ]}))
    assert resolve_shards(tmp_path, "train") == [str(tmp_path / "train-000-000000.tar")]
    assert len(resolve_shards(str(tmp_path / "*.tar"))) == 2
    with pytest.raises(UserError, match="matches no shard"):
        resolve_shards(str(tmp_path / "nothing-*.tar"))
