"""Domain randomization of the procedural renderer and the build: exact masks under the perspective
homography, camera geometry, textures, the style field of every sample, byte-identical rebuilds with
the new defaults, and one-line exit-2 range checks of every new key."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from datagen.cli import main as datagen_main
from datagen.render import FAMILY_MODULES
from datagen.render.draw import Light
from datagen.render.randomize import DR_STREAM, RenderRandomization, SceneRandomizer, camera_homography
from datagen.render.scene import finalize
from datagen.render.textures import TEXTURE_KINDS, random_texture
from datagen.sources.procedural import ProceduralSource
from datagen.tasks import get_task
from slotnet.config import load_config
from slotnet.imageio import encode_jpeg
from slotnet.shardio import iter_tar_samples
from slotnet.triplets import decode_triplet
from tests.helpers.jpeg import jpeg_quant_tables
from tests.helpers.paths import DATAGEN_DEFAULTS

DEFAULTS = DATAGEN_DEFAULTS
FAST = ["source.backend=procedural", "removal.backend=oracle", "prompts.backend=template", "outpaint.backend=procedural",
        "canvas.size=96", "source.size=96", "seed=0"]


def _scene(task: str, size: int, seed: int):  # type: ignore[no-untyped-def]
    import importlib

    spec = get_task(task)
    rng = np.random.default_rng(seed)
    light = Light.from_angles(-60.0, 50.0)
    dr = SceneRandomizer(RenderRandomization.from_config(None), np.random.default_rng([seed, DR_STREAM]))
    return importlib.import_module(FAMILY_MODULES[spec.family]).build(dict(spec.params), rng, light, size, view_deg=20.0, dr=dr)


@pytest.mark.parametrize("task", ["egg in egg carton", "fruit in organizer", "bread in toaster"])
def test_every_mask_is_the_nearest_warp_of_the_unwarped_mask_under_the_homography(task: str) -> None:
    scene = _scene(task, 120, 4)
    flat = finalize(scene, None)
    homography = camera_homography(scene.height, scene.width, 35.0, 12.0, 0.9)
    tilted = finalize(scene, homography)
    size = (scene.width, scene.height)

    def warp_mask(mask: np.ndarray) -> np.ndarray:
        return cv2.warpPerspective(mask.astype(np.uint8), homography, size, flags=cv2.INTER_NEAREST) > 0

    assert tilted.slot_masks.keys() == flat.slot_masks.keys() and tilted.object_masks.keys() == flat.object_masks.keys()
    for slot_id, mask in flat.slot_masks.items():
        np.testing.assert_array_equal(tilted.slot_masks[slot_id], warp_mask(mask))  # bit for bit
    for slot_id, mask in flat.object_masks.items():
        np.testing.assert_array_equal(tilted.object_masks[slot_id], warp_mask(mask))
        assert tilted.object_masks[slot_id].any()
    # the image and alpha went through the same matrix (bilinear): they agree with the warp of the
    # unwarped render up to interpolation (premultiplied vs straight colour, the 1/255 alpha cut)
    alpha = cv2.warpPerspective(flat.alpha, homography, size, flags=cv2.INTER_LINEAR)
    assert np.abs(alpha - tilted.alpha).max() < 0.02
    image = cv2.warpPerspective(flat.end_image, homography, size, flags=cv2.INTER_LINEAR)
    solid = cv2.erode((tilted.alpha > 0.999).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert solid.sum() > 100 and np.abs(image[solid].astype(int) - tilted.end_image[solid]).mean() < 1.0


def test_camera_homography_geometry() -> None:
    np.testing.assert_allclose(camera_homography(100, 200, 0.0, 0.0, 1.5), np.eye(3), atol=1e-9)
    h = camera_homography(100, 200, 30.0, 0.0, 1.0)
    corners = cv2.perspectiveTransform(np.float64([[[-0.5, -0.5], [199.5, -0.5], [199.5, 99.5], [-0.5, 99.5]]]), h)[0]
    assert corners[:, 0].min() >= -0.5 - 1e-6 and corners[:, 0].max() <= 199.5 + 1e-6  # still inside the canvas
    assert corners[:, 1].min() >= -0.5 - 1e-6 and corners[:, 1].max() <= 99.5 + 1e-6
    top, bottom = corners[1, 0] - corners[0, 0], corners[2, 0] - corners[3, 0]
    assert top < 0.9 * bottom  # positive tilt: the top (far) edge recedes


def test_source_records_the_camera_within_the_configured_tilt() -> None:
    cfg = {"num_sources": 2, "source": {"size": 96, "perspective_deg": 20.0}}
    for seed in range(6):
        image = ProceduralSource(cfg).load("egg in egg carton", "egg_in_egg_carton_0000", seed)
        camera = image.params["camera"]
        assert 0.0 <= camera["tilt_deg"] <= 20.0 and 0.9 <= camera["focal"] <= 2.5
        assert 0.5 <= camera["specular_gain"] <= 2.0 and np.asarray(camera["homography"]).shape == (3, 3)
    flat = ProceduralSource({"num_sources": 1, "source": {"size": 96, "perspective_deg": 0.0}})
    assert flat.load("egg in egg carton", "egg_in_egg_carton_0000", 1).params["camera"]["tilt_deg"] == 0.0


def test_randomization_defaults_match_defaults_yaml() -> None:
    assert RenderRandomization.from_config(load_config(DEFAULTS, None, [])) == RenderRandomization.from_config(None)


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_textures_are_seeded_valid_and_not_flat(kind: str) -> None:
    a, info = random_texture(np.random.default_rng(3), (48, 64), kinds=(kind,))
    b, _ = random_texture(np.random.default_rng(3), (48, 64), kinds=(kind,))
    assert a.shape == (48, 64, 3) and a.dtype == np.float32 and 0.0 <= a.min() and a.max() <= 1.0
    assert np.array_equal(a, b) and info["kind"] == kind and a.std() > 0.005
    json.dumps(info)


def _metas(out: Path) -> list[dict]:
    manifest = json.loads((out / "manifest.json").read_text())
    return [decode_triplet(s).meta for sh in manifest["shards"] for s in iter_tar_samples(out / sh["name"])]


def test_every_sample_says_its_style_and_the_fraction_is_honoured(tmp_path: Path) -> None:
    for fraction, expected in (("0", {"removal"}), ("1", {"video"})):
        out = tmp_path / f"f{fraction}"
        assert datagen_main(["build", "--task", "egg in egg carton", "--no-progress", "--out", str(out), *FAST, "num_sources=2",
                             "per_slot=3", "canvas.scale=[0.15,0.3]", f"canvas.video_fraction={fraction}"]) == 0
        metas = _metas(out)
        assert metas and {m["style"] for m in metas} == expected
        assert all(("pick_object_in_start" in m) == (fraction == "1") for m in metas)
        # photometric jitter is on by default, on both frames
        assert all("photometric_jitter" in m["camera"]["start"] and "photometric_jitter" in m["camera"]["end"] for m in metas)
    # the stored JPEGs are the camera's: their quantisation tables are those of the recorded quality
    tables = {q: jpeg_quant_tables(encode_jpeg(np.full((8, 8, 3), 128, np.uint8), q)) for q in range(60, 96)}
    manifest = json.loads((out / "manifest.json").read_text())
    qualities = set()
    for sample in (s for sh in manifest["shards"] for s in iter_tar_samples(out / sh["name"])):
        camera = json.loads(sample["json"])["camera"]
        for frame in ("start", "end"):
            quality = camera[frame]["photometric_jitter"]["jpeg_quality"]
            assert jpeg_quant_tables(sample[f"{frame}.jpg"]) == tables[quality]
            qualities.add(quality)
    assert len(qualities) > 3


def test_default_build_is_byte_identical_for_one_seed(tmp_path: Path) -> None:
    def build(out: Path, *extra: str) -> int:
        return datagen_main(["build", "--task", "mug on coaster", "--no-progress", "--out", str(out), *FAST,
                             "num_sources=2", "per_slot=2", *extra])

    assert build(tmp_path / "a") == 0 and build(tmp_path / "b", "workers=2") == 0
    a = {p.name: p.read_bytes() for p in sorted((tmp_path / "a").glob("*.tar"))}
    b = {p.name: p.read_bytes() for p in sorted((tmp_path / "b").glob("*.tar"))}
    assert a and a == b
    styles = {m["style"] for m in _metas(tmp_path / "a")}
    assert styles <= {"removal", "video"}


@pytest.mark.parametrize("override, needle", [
    ("canvas.video_fraction=1.5", "canvas.video_fraction must be in [0, 1]"),
    ("canvas.video_where.table=1.5", "canvas.video_where must be a mapping whose values are in [0, 1] (table: 1.5)"),
    ("slots_per_source=0", "slots_per_source must be in [1, inf] or null"),
    ("canvas.fill=[0.9,0.2]", "canvas.fill must be [lo, hi] numbers with 0 < lo <= hi <= 1 or null"),
    ("canvas.video_where.hand=1", "unknown config key 'canvas.video_where.hand'"),
    ("canvas.jitter_jpeg=[90,50]", "canvas.jitter_jpeg must be [lo, hi]"),
    ("canvas.jitter_exposure=-0.1", "canvas.jitter_exposure must be in [0, 1)"),
    ("canvas.clutter_copies=[0,99]", "canvas.clutter_copies must be [lo, hi]"),
    ("canvas.shadow_prob=2", "canvas.shadow_prob must be in [0, 1]"),
    ("canvas.defocus_max=0.5", "canvas.defocus_max must be in [0, 0.05]"),
    ("source.perspective_deg=90", "source.perspective_deg must be in [0, 60]"),
    ("source.focal=[0,1]", "source.focal must be [lo, hi]"),
    ("source.texture_prob=1.2", "source.texture_prob must be in [0, 1]"),
    ("outpaint.distractors=[3,1]", "outpaint.distractors must be [lo, hi]"),
    ("outpaint.work_side=8", "outpaint.work_side must be in [64, inf]"),
    ("canvas.video_fraction=lots", "canvas.video_fraction must be float"),
    ("canvas.photometric_jitter=maybe", "canvas.photometric_jitter must be bool"),
])
def test_bad_randomization_values_are_one_line_and_exit_2(override: str, needle: str, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture) -> None:
    code = datagen_main(["build", "--task", "egg in egg carton", "--no-progress", "--out", str(tmp_path / "o"), *FAST, override])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error:") and needle in err[0], err
    assert not (tmp_path / "o" / "manifest.json").exists()
