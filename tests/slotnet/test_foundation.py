"""Foundation: layered configs, backend registries, triplet encode/decode, image I/O errors."""
from __future__ import annotations

import json
import sys
import types
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pytest

from slotnet.config import config_hash, load_config, save_config
from slotnet.errors import SampleError, UserError
from slotnet.imageio import gray_difference, read_image, read_mask
from slotnet.registry import BackendRegistry
from slotnet.triplets import check_key, decode_triplet, encode_triplet, resolve_shards, slugify
from tests.helpers.paths import REPO_ROOT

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
    def available(cls, cfg: Mapping[str, Any], context: Any) -> tuple[bool, str]:
        return (cfg.get("model") is not None, "model is not set" if cfg.get("model") is None else "model set")

    def __init__(self, cfg: Mapping[str, Any]) -> None:
        self.cfg = cfg


class _Slow(_Fast):
    name, priority = "slow", 10

    @classmethod
    def available(cls, cfg: Mapping[str, Any], context: Any) -> tuple[bool, str]:
        return True, "always"


def test_registry_auto_prefers_available_high_priority(monkeypatch: pytest.MonkeyPatch) -> None:
    for mod_name, cls in (("_fake_fast", _Fast), ("_fake_slow", _Slow)):
        module = types.ModuleType(mod_name)
        vars(module)["BACKEND"] = cls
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


# ------------------------------------------------------------------------------------- config _base_


def test_base_files_are_merged_under_the_file(tmp_path: Path) -> None:
    (tmp_path / "common").mkdir()
    (tmp_path / "common" / "root.yaml").write_text("seed: 1\nname: root\ncanvas:\n  size: 64\n")
    (tmp_path / "common" / "mid.yaml").write_text("_base_: root.yaml\nname: mid\nlr: 0.5\n")  # relative to mid.yaml
    (tmp_path / "other.yaml").write_text("flag: true\nlr: 0.25\n")
    (tmp_path / "top.yaml").write_text("_base_: [common/mid.yaml, other.yaml]\ncanvas:\n  scale: [0.1, 0.2]\n")
    cfg = load_config(DEFAULTS, tmp_path / "top.yaml", ["seed=5"])
    assert (cfg.seed, cfg.name, cfg.lr, cfg.flag) == (5, "mid", 0.25, True)  # later layers win, overrides last
    assert cfg.canvas == {"size": 64, "scale": [0.1, 0.2]} and "_base_" not in cfg


@pytest.mark.parametrize("files, message", [
    ({"a.yaml": "_base_: b.yaml\n", "b.yaml": "_base_: a.yaml\n"}, r"config file .*a\.yaml: _base_ makes a cycle"),
    ({"a.yaml": "_base_: a.yaml\nseed: 1\n"}, "_base_ makes a cycle"),
    ({"a.yaml": "_base_: nowhere.yaml\n"}, r"config file .*a\.yaml: _base_ nowhere\.yaml does not exist"),
    ({"a.yaml": "_base_: {x: 1}\n"}, r"a\.yaml: _base_ must be a file path"),
    ({"a.yaml": "_base_: b.yaml\n", "b.yaml": "sede: 1\n"}, r"config file .*b\.yaml: unknown config key 'sede'"),
])
def test_base_errors_name_the_file(tmp_path: Path, files: dict[str, str], message: str) -> None:
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    with pytest.raises(UserError, match=message):
        load_config(DEFAULTS, tmp_path / "a.yaml")


# ---------------------------------------------------------------------------------------------- seeds


def test_one_seed_derivation_keeps_its_golden_values() -> None:
    from slotnet.seeding import derive_fraction, derive_seed

    # json [seed, *parts] -> sha256 -> 63 bits: existing shards reproduce only if these never change.
    assert derive_seed(0) == 7520536977032167579
    assert derive_seed(0, "a", 1) == 7376671040889259502
    assert derive_seed(7, "aug", "egg in egg carton", "src_01", 3, 2) == 3212237308296096185
    assert derive_seed(123, "prompt", "t", None, True, 1.5) == 7099095022668856603
    assert derive_seed(0, "a", 1) != derive_seed(0, "a1") != derive_seed(0, "a", "1")
    assert 0 <= derive_fraction(3, "x") < 1 and all(0 <= derive_seed(s, "k") < 2**63 for s in range(50))


# -------------------------------------------------------------------------------------- devices/dtypes


def test_devices_and_dtypes_are_parsed_in_one_place(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    import torch

    from datagen import hf
    from slotnet import devices

    assert devices.resolve_device("cpu") == torch.device("cpu") and devices.resolve_device("CPU").type == "cpu"
    assert devices.resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(UserError, match="--device 'tpu' is unknown"):
        devices.resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(UserError, match="device=? ?cuda:1: CUDA is not available|CUDA is not available"):
            devices.resolve_device("cuda:1")
        assert hf.select_device("auto") == "cpu"
    assert devices.resolve_dtype("fp32", "cpu") == torch.float32 == devices.resolve_dtype("no", "cpu")
    with pytest.raises(UserError, match="--dtype fp16: fp16 on CPU"):
        devices.resolve_dtype("fp16", "cpu")
    with pytest.raises(UserError, match="dtype='int3' is unknown|dtype 'int3' is unknown"):
        hf.select_dtype("int3", "cpu")
    # bf16 on CPU: auto picks it only where native (AVX512-BF16/AMX); an explicit bf16 always runs,
    # with one warning line per process where it is emulated.
    for native in (True, False):
        monkeypatch.setattr(devices, "_this_cpu_has_native_bf16", lambda native=native: native)
        monkeypatch.setattr(devices, "_emulated_bf16_warned", [])
        capsys.readouterr()
        assert devices.resolve_dtype("auto", "cpu") == (torch.bfloat16 if native else torch.float32)
        assert devices.resolve_dtype("bf16", torch.device("cpu")) == torch.bfloat16
        assert devices.resolve_dtype("bfloat16", "cpu", option="dtype") == torch.bfloat16
        err = capsys.readouterr().err
        if native:
            assert err == ""
        else:
            assert err.count("\n") == 1 and err.startswith("warning: --dtype bf16: this CPU has no native bf16")
            assert "emulated and slower than fp32" in err
    assert devices.autocast_dtype(torch.float32) is None and devices.autocast_dtype(torch.bfloat16) == torch.bfloat16
    assert devices.mixed_precision_name(torch.float32) == "no" and devices.dtype_name(None) == "fp32"


def test_native_bf16_detection_needs_avx512_kernels_and_a_bf16_flag() -> None:
    from slotnet.devices import cpu_has_native_bf16

    assert cpu_has_native_bf16("AVX512", frozenset({"avx512f", "avx512_bf16"}))
    assert cpu_has_native_bf16("AVX512", frozenset({"amx_bf16", "amx_tile"}))
    assert not cpu_has_native_bf16("AVX512", frozenset({"avx512f"}))  # AVX-512 without bf16 (e.g. Skylake)
    assert not cpu_has_native_bf16("AVX2", frozenset({"avx2", "avx512_bf16"}))  # torch runs its AVX2 kernels
    assert not cpu_has_native_bf16("DEFAULT", frozenset())


# ------------------------------------------------------------------------------------- atomic writes


def test_atomic_writes_create_parents_and_leave_no_temporaries(tmp_path: Path) -> None:
    from slotnet.fsutil import atomic_directory, atomic_path, atomic_write_bytes, atomic_write_json, atomic_write_text

    target = tmp_path / "a" / "b" / "r.json"
    atomic_write_json(target, {"x": 1})
    assert json.loads(target.read_text()) == {"x": 1}
    with pytest.raises(ValueError):
        atomic_write_json(target, {"x": float("nan")})  # strict JSON; the old file stays
    assert json.loads(target.read_text()) == {"x": 1}
    atomic_write_text(tmp_path / "t.txt", "héllo")
    assert atomic_write_bytes(tmp_path / "t.bin", b"\x00\x01").read_bytes() == b"\x00\x01"
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "w.bin") as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("writer died")
    assert not (tmp_path / "w.bin").exists()
    (tmp_path / "final").mkdir()
    (tmp_path / "final" / "old.txt").write_text("old")
    with atomic_directory(tmp_path / "final") as folder:
        (folder / "new.txt").write_text("new")
        assert (tmp_path / "final" / "old.txt").is_file()  # the old folder stays until the new one is complete
    assert sorted(p.name for p in (tmp_path / "final").iterdir()) == ["new.txt"]
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
    (tmp_path / "file").write_text("x")
    with pytest.raises(UserError, match="cannot create folder .*file"):
        atomic_write_text(tmp_path / "file" / "inner.txt", "y")


def test_leftover_temporaries_of_one_target_are_removed_files_and_folders_alike(tmp_path: Path) -> None:
    from slotnet.fsutil import remove_leftover_temporaries, temp_sibling

    target = tmp_path / "shard.tar"
    target.write_bytes(b"kept")
    left_file, left_dir, old_style = temp_sibling(target), temp_sibling(target), tmp_path / "shard.tar.tmp"
    left_file.write_bytes(b"half")
    left_dir.mkdir()
    (left_dir / "inner.bin").write_bytes(b"x")
    old_style.write_bytes(b"older writer")
    other = temp_sibling(tmp_path / "shard.tar2")  # another target's temporary stays
    other.write_bytes(b"not ours")
    extra = tmp_path / "shard.tar.partial"
    extra.mkdir()
    removed = remove_leftover_temporaries(target, also=[extra, tmp_path / "absent"])
    assert sorted(removed) == sorted([left_file, left_dir, old_style, extra])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["shard.tar", other.name])
    assert target.read_bytes() == b"kept" and remove_leftover_temporaries(target) == []


# ----------------------------------------------------------------------------------------- CLI errors


@pytest.mark.parametrize("prog, argv, needle", [
    ("slotnet", ["predict", "--no-such-flag"], "slotnet predict:"),
    ("slotnet", ["predict", "--checkpoint", "c", "--out", "m.png", "--no-such-flag"], "unrecognized arguments: --no-such-flag"),
    ("slotnet", ["bogus"], "invalid choice: 'bogus'"),
    ("slotnet", [], "a command is required"),
    ("train", ["slotnet", "--config", "missing.yaml"], "config file missing.yaml does not exist"),
    ("train", ["slotnet", "--no-such-flag"], "unrecognized arguments: --no-such-flag"),
    ("train", ["slotnet", "train.max_stepz=3"], "unknown config key 'train.max_stepz'"),
    ("datagen", ["build", "--no-such-flag"], "datagen build:"),
])
def test_usage_errors_are_one_line_and_exit_2(prog: str, argv: list[str], needle: str, tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    import importlib

    monkeypatch.chdir(tmp_path)
    main = importlib.import_module(f"{prog}.cli").main
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], captured.err
    assert captured.out == ""


def test_usage_errors_of_the_installed_commands(tmp_path: Path) -> None:
    """The console scripts themselves (a real process): one line on stderr, exit status 2."""
    import subprocess

    bin_dir = Path(sys.executable).parent
    for argv in (["slotnet", "predict", "--no-such-flag"], ["train", "slotnet", "--config", "missing.yaml"]):
        proc = subprocess.run([str(bin_dir / argv[0]), *argv[1:]], cwd=tmp_path, capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 2 and proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1, proc.stderr


def test_help_exits_0(capsys: pytest.CaptureFixture) -> None:
    from slotnet.cli import main

    assert main(["--help"]) == 0 and "predict" in capsys.readouterr().out
    assert main(["evaluate", "--help"]) == 0 and "--data" in capsys.readouterr().out


# ------------------------------------------------------------------------------------------- configs


@pytest.mark.parametrize("name", ["slotnet_cpu_tiny.yaml", "slotnet_vit_b.yaml"])
def test_shipped_configs_list_only_what_differs_from_the_defaults(name: str) -> None:
    """A key equal to its train/defaults.yaml value is allowed only as a paper value, marked with its source."""
    import yaml

    repo = REPO_ROOT
    defaults = yaml.safe_load((repo / "train" / "defaults.yaml").read_text())
    path = repo / "configs" / name
    lines = path.read_text().splitlines()

    def marked(key: str) -> bool:
        return any(line.strip().startswith(f"{key}:") and "paper" in line for line in lines)

    def walk(config: Mapping[str, Any], default: Mapping[str, Any], parents: tuple[str, ...]) -> list[str]:
        same = []
        for key, value in config.items():
            assert key in default, f"{path}: unknown key {'.'.join((*parents, key))}"
            if isinstance(value, dict):
                same += walk(value, default[key], (*parents, key))
            elif value == default[key] and not (marked(key) or any(marked(p) for p in parents)):
                same.append(".".join((*parents, key)))
        return same

    assert walk(yaml.safe_load(path.read_text()), defaults, ()) == []
    load_config(repo / "train" / "defaults.yaml", path)  # and it resolves


def test_read_json_object_names_the_file_for_each_bad_case(tmp_path: Path) -> None:
    from slotnet.fsutil import read_json_object

    good = tmp_path / "good.json"
    good.write_text('{"a": 1}')
    assert read_json_object(good) == {"a": 1}
    for name, text, needle in (("bad.json", "{nope", "not valid JSON"), ("list.json", "[1, 2]", "the top level must be a JSON object")):
        (tmp_path / name).write_text(text)
        with pytest.raises(UserError, match=rf"{name}: {needle}"):
            read_json_object(tmp_path / name)
    with pytest.raises(UserError, match="missing.json: cannot read"):
        read_json_object(tmp_path / "missing.json")


def test_get_setting_treats_missing_and_null_as_the_default() -> None:
    from slotnet.config import get_setting

    cfg = {"a": {"b": 3, "n": None}, "s": 1}
    assert get_setting(cfg, "a.b", 9) == 3 and get_setting(cfg, "s", 9) == 1
    assert get_setting(cfg, "a.n", 9) == 9 and get_setting(cfg, "a.zz", 9) == 9 and get_setting(cfg, "s.x", 9) == 9
    assert get_setting(None, "a.b", 9) == 9  # backends built without a config


def test_the_shipped_datagen_cpu_config_loads_validates_and_differs_from_the_defaults() -> None:
    import yaml

    from datagen.pipeline import validate_config

    repo = REPO_ROOT
    cfg = load_config(repo / "datagen" / "defaults.yaml", repo / "configs" / "datagen_cpu_tiny.yaml")
    validate_config(cfg)  # typed by load_config, range-checked here
    defaults = yaml.safe_load((repo / "datagen" / "defaults.yaml").read_text())
    shipped = yaml.safe_load((repo / "configs" / "datagen_cpu_tiny.yaml").read_text())

    def same(config: Mapping[str, Any], default: Mapping[str, Any], prefix: str = "") -> list[str]:
        out = []
        for key, value in config.items():
            if isinstance(value, dict):
                out += same(value, default[key], f"{prefix}{key}.")
            elif value == default[key]:
                out.append(prefix + key)
        return out

    assert same(shipped, defaults) == []
    assert cfg.canvas.fill == [0.15, 0.8] and cfg.slots_per_source == 2 and cfg.canvas.size == 256
