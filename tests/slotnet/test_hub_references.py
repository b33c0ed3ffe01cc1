"""Model references as hub ids: a local Hugging Face cache built from tiny random-weight models.

The cache is laid out as huggingface_hub writes it (``models--org--name/snapshots/<commit>/...``
and ``refs/<revision>``), and every test runs with ``HF_HUB_OFFLINE=1``: an id in the cache loads in
every stage (datagen, slotnet, train, slerp), one that is not is one line and exit 2.
"""
from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from slotnet import hub
from slotnet.errors import UserError
from slotnet.model import SlotNet, SlotNetConfig

pytestmark = pytest.mark.usefixtures("torch_one_thread")
DATAGEN_DEFAULTS = Path(__file__).resolve().parents[2] / "datagen" / "defaults.yaml"


def cache_model(cache: Path, repo_id: str, folder: Path, revision: str = "main") -> Path:
    """Put ``folder`` into the hub cache ``cache`` as ``repo_id`` at ``revision``; return the snapshot folder."""
    commit = hashlib.sha1(f"{repo_id}@{revision}".encode()).hexdigest()
    repo = cache / ("models--" + repo_id.replace("/", "--"))
    snapshot = repo / "snapshots" / commit
    shutil.copytree(folder, snapshot)
    (repo / "refs").mkdir(parents=True, exist_ok=True)
    (repo / "refs" / revision).write_text(commit)
    return snapshot


@pytest.fixture()
def offline_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty hub cache under tmp_path, with HF_HOME / HF_HUB_CACHE pointing at it and HF_HUB_OFFLINE=1."""
    cache = tmp_path / "hf" / "hub"
    cache.mkdir(parents=True)
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    monkeypatch.setenv("HF_HUB_CACHE", str(cache))
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    return cache


def tiny_sam_folder(folder: Path) -> Path:
    from transformers import SamModel

    torch.manual_seed(7)
    SamModel(SlotNetConfig.from_preset("tiny", image_size=64, patch_size=8).sam_config()).save_pretrained(folder)
    return folder


def tiny_dinov2_folder(folder: Path) -> Path:
    from transformers import Dinov2Config, Dinov2Model

    torch.manual_seed(0)
    Dinov2Model(Dinov2Config(hidden_size=32, num_hidden_layers=2, num_attention_heads=2, intermediate_size=64, image_size=56,
                             patch_size=14)).save_pretrained(folder)
    return folder


def same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_reference_grammar() -> None:
    assert hub.parse_hub_id("facebook/sam-vit-base") == hub.HubId("facebook/sam-vit-base", None)
    assert hub.parse_hub_id("facebook/sam-vit-base@v1.0") == hub.HubId("facebook/sam-vit-base", "v1.0")
    assert str(hub.parse_hub_id("a/b@main")) == "a/b@main"
    for not_an_id in ("runs/x/checkpoint-5/model", "gpt2", "/abs/path", "a/b@", "a/b@c@d", ""):
        assert hub.parse_hub_id(not_an_id) is None, not_an_id


def test_cached_ids_and_revisions_resolve_offline(offline_cache: Path, tmp_path: Path) -> None:
    folder = SlotNet(SlotNetConfig.from_preset("tiny", image_size=64)).save_pretrained(tmp_path / "net")
    main = cache_model(offline_cache, "org/tiny-slotnet", folder)
    tagged = cache_model(offline_cache, "org/tiny-slotnet", folder, revision="v1")
    assert hub.resolve("org/tiny-slotnet", "--checkpoint") == str(main)
    assert hub.resolve("org/tiny-slotnet@v1", "--checkpoint") == str(tagged)
    assert hub.resolve(f"org/tiny-slotnet@{main.name}", "--checkpoint") == str(main)  # a commit hash
    assert hub.resolve(str(folder), "--checkpoint") == str(folder.resolve())  # a local path wins
    assert hub.resolve_cached("org/tiny-slotnet") == (str(main), "hub id org/tiny-slotnet (local cache)")
    assert same_weights(SlotNet.from_pretrained("org/tiny-slotnet@v1"), SlotNet.from_pretrained(folder))


def test_a_missing_id_offline_is_one_line_and_auto_wants_local_weights(offline_cache: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(UserError) as info:
        hub.resolve("org/not-cached@v2", "model.init_from")
    message = str(info.value)
    assert "\n" not in message and message.startswith("model.init_from org/not-cached@v2: not a local path")
    assert "HF_HUB_OFFLINE=1" in message and str(offline_cache) in message
    with pytest.raises(UserError, match=r"^--checkpoint runs/x/y/z: does not exist"):
        hub.resolve("runs/x/y/z", "--checkpoint")
    refs = {"removal.model": "org/not-cached"}
    assert hub.check_refs(refs, {}) == (False, "removal.model: hub id org/not-cached is not in the local Hugging Face cache")
    assert hub.check_refs(refs, {"requested": True}) == (
        False, "removal.model: hub id org/not-cached is not in the local Hugging Face cache and HF_HUB_OFFLINE=1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "0")  # online: a named backend may download, auto still wants local weights
    assert hub.check_refs(refs, {"requested": True}) == (
        True, "models resolve (removal.model=org/not-cached)")
    assert not hub.check_refs(refs, {})[0]


def test_a_cached_id_loads_in_every_stage(offline_cache: Path, tmp_path: Path, tiny_models: dict[str, Path],
                                          capsys: pytest.CaptureFixture) -> None:
    from datagen.pipeline.stages import REGISTRIES
    from datagen.removal.sdxl import SDXLRemoval
    from slerp.place import DEFAULTS as SLERP_DEFAULTS
    from slerp.similar import SIMILAR
    from slotnet.baselines import ObjectBoxBaseline
    from slotnet.checkpoints import slotnet_from_sam
    from slotnet.cli import main as slotnet_main
    from slotnet.config import load_config
    from train.cli import load_train_config
    from train.setup import build_model

    sam = tiny_sam_folder(tmp_path / "sam")
    cache_model(offline_cache, "org/tiny-sam", sam)
    cache_model(offline_cache, "org/tiny-inpaint", tiny_models["inpaint"])
    cache_model(offline_cache, "org/tiny-dinov2", tiny_dinov2_folder(tmp_path / "dinov2"))
    # slotnet: init --from-sam with a hub id, then that checkpoint as a hub id
    assert slotnet_main(["init", "--from-sam", "org/tiny-sam", "--out", str(tmp_path / "C")]) == 0
    from_id = SlotNet.from_pretrained(tmp_path / "C")
    assert same_weights(from_id, slotnet_from_sam(sam))
    cache_model(offline_cache, "org/tiny-slotnet", tmp_path / "C", revision="v1")
    assert same_weights(SlotNet.from_pretrained("org/tiny-slotnet@v1"), from_id)
    assert ObjectBoxBaseline("org/tiny-sam").image_size == 64  # evaluate --sam
    # train: model.init_from
    cfg = load_train_config(None, ["model.init_from=org/tiny-slotnet@v1", "data.train=unused", f"output_dir={tmp_path}/run"])
    assert same_weights(build_model(cfg), from_id)
    # datagen: auto takes the learned removal when the id is cached, and it loads
    datagen_cfg = load_config(DATAGEN_DEFAULTS, None, ["removal.model=org/tiny-inpaint"])
    assert REGISTRIES["removal"].resolve("auto", datagen_cfg, {})[0] == "sdxl"
    assert SDXLRemoval.available(datagen_cfg, {}) == (True, "models resolve locally (removal.model=org/tiny-inpaint)")
    assert SDXLRemoval(datagen_cfg).model_path == str(next((offline_cache / "models--org--tiny-inpaint" / "snapshots").iterdir()))
    # slerp: a model key
    slerp_cfg = load_config(SLERP_DEFAULTS, None, ["slots.model=org/tiny-dinov2", "slots.dinov2_side=56"])
    assert SIMILAR.resolve("auto", slerp_cfg)[0] == "dinov2"
    assert SIMILAR.create("dinov2", slerp_cfg).model.config.hidden_size == 32


@pytest.mark.parametrize("argv", [
    ["slotnet", "init", "--from-sam", "org/missing", "--out", "{tmp}/C"],
    ["slotnet", "predict", "--checkpoint", "org/missing", "--start", "{tmp}/a.png", "--end", "{tmp}/a.png", "--out", "{tmp}/m.png"],
    ["train", "slotnet", "model.init_from=org/missing", "data.train={tmp}/data", "output_dir={tmp}/run"],
    ["datagen", "build", "--task", "mug on coaster", "--out", "{tmp}/D", "removal.backend=sdxl", "removal.model=org/missing"],
    ["slerp", "place", "--scene", "{tmp}/b/view_0000", "--out", "{tmp}/O", "slots.backend=dinov2", "slots.model=org/missing"],
    ["slerp", "place", "--scene", "{tmp}/b/view_0000", "--out", "{tmp}/O", "--checkpoint", "org/missing"],
], ids=["init", "predict", "train", "datagen", "slerp-model", "slerp-checkpoint"])
def test_a_missing_id_offline_exits_2_with_one_line(argv: list[str], offline_cache: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    import importlib

    from slotnet.imageio import write_image

    write_image(tmp_path / "a.png", np.zeros((8, 8, 3), np.uint8))
    if argv[0] == "train":
        from train.testing import write_toy_dataset

        write_toy_dataset(tmp_path / "data", splits=("train",), per_shard=2, size=32)
    if argv[0] == "slerp":
        from slerp.cli import main as slerp_main

        assert slerp_main(["benchmark", "--out", str(tmp_path / "b"), "--setting", "view", "--n", "1"]) == 0
        capsys.readouterr()
    main = importlib.import_module(f"{argv[0]}.cli").main
    code = main([a.replace("{tmp}", str(tmp_path)) for a in argv[1:]])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "org/missing" in err and "HF_HUB_OFFLINE=1" in err


def test_online_an_explicit_id_asks_the_hub_for_that_revision(tmp_path: Path) -> None:
    """Online (HF_HUB_OFFLINE=0) a hub id that is not cached is asked for at HF_ENDPOINT; a 404 is one line, exit 2."""
    import http.server
    import os
    import subprocess
    import sys
    import threading

    from slotnet.imageio import write_image

    asked: list[str] = []

    class NotFound(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # the http.server hook name
            asked.append(self.path)
            self.send_response(404)
            self.send_header("X-Error-Code", "RepoNotFound")
            self.send_header("Content-Length", "0")
            self.end_headers()

        do_HEAD = do_GET

        def log_message(self, *args: object) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), NotFound)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        write_image(tmp_path / "a.png", np.zeros((8, 8, 3), np.uint8))
        env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2]), "HF_HUB_OFFLINE": "0",
               "HF_ENDPOINT": f"http://127.0.0.1:{server.server_port}", "HF_HOME": str(tmp_path / "hf")}
        env.pop("HF_HUB_CACHE", None)
        done = subprocess.run([sys.executable, "-m", "slotnet", "predict", "--checkpoint", "org/not-here@v2", "--start",
                               str(tmp_path / "a.png"), "--end", str(tmp_path / "a.png"), "--out", str(tmp_path / "m.png")],
                              env=env, capture_output=True, text=True, timeout=120)
    finally:
        server.shutdown()
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert done.stderr.startswith("error: checkpoint org/not-here@v2: cannot be downloaded from the Hugging Face hub")
    assert any(p.startswith("/api/models/org/not-here/revision/v2") for p in asked), asked
