"""Learned slerp backends on tiny random-weight models built from configs, saved with save_pretrained
and loaded through the real ``from_pretrained(local_dir)`` path; ``auto`` falls back when weights are absent."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slerp.place import DEFAULTS
from slotnet.config import load_config
from slotnet.errors import UserError


def tiny_lightglue(folder: Path) -> Path:
    import torch
    from transformers import LightGlueConfig, LightGlueForKeypointMatching, SuperPointConfig
    from transformers.models.lightglue.image_processing_pil_lightglue import LightGlueImageProcessorPil

    superpoint = SuperPointConfig(encoder_hidden_sizes=[8, 8, 16, 16], decoder_hidden_size=32, descriptor_decoder_dim=32,
                                  max_keypoints=128, keypoint_threshold=0.0)
    # filter_threshold < 0: random weights give low match scores; keep every mutual match
    config = LightGlueConfig(keypoint_detector_config=superpoint.to_dict(), descriptor_dim=32, num_hidden_layers=2,
                             num_attention_heads=2, filter_threshold=-1.0)
    torch.manual_seed(0)
    LightGlueForKeypointMatching(config).save_pretrained(folder)
    LightGlueImageProcessorPil(size={"height": 128, "width": 128}).save_pretrained(folder)
    return folder


def tiny_efficientloftr(folder: Path) -> Path:
    import torch
    from transformers import EfficientLoFTRConfig, EfficientLoFTRForKeypointMatching
    from transformers.models.efficientloftr.image_processing_pil_efficientloftr import EfficientLoFTRImageProcessorPil

    # head dim 8 is what the rotary embedding of this implementation expects (hidden 64 / 8 heads)
    config = EfficientLoFTRConfig(stage_num_blocks=[1, 1, 1, 1], out_features=[16, 16, 32, 64], hidden_size=64,
                                  num_attention_layers=1, num_attention_heads=8, coarse_matching_threshold=0.0)
    torch.manual_seed(0)
    EfficientLoFTRForKeypointMatching(config).save_pretrained(folder)
    EfficientLoFTRImageProcessorPil(size={"height": 128, "width": 128}).save_pretrained(folder)
    return folder


def textured_pair() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    import cv2

    base = cv2.resize((rng.random((30, 40, 3)) * 255).astype(np.uint8), (160, 120), interpolation=cv2.INTER_CUBIC)
    shifted = np.roll(base, (5, 7), axis=(0, 1))
    return base, shifted


@pytest.mark.parametrize("backend, builder, key", [("lightglue", tiny_lightglue, "lightglue_model"),
                                                   ("efficientloftr", tiny_efficientloftr, "efficientloftr_model")])
def test_learned_matchers_run_from_a_local_folder(tmp_path: Path, backend: str, builder, key: str) -> None:
    from slerp.matching import MATCHING

    folder = builder(tmp_path / backend)
    cfg = load_config(DEFAULTS, None, [f"matching.{key}={folder}", "matching.patch_side=128"])
    name, reason = MATCHING.resolve("auto", cfg)
    assert name == backend, reason
    matcher = MATCHING.create(backend, cfg)
    a, b = textured_pair()
    box_a, box_b = (20, 10, 140, 100), (30, 15, 150, 110)
    matches = matcher.match(a, box_a, b, box_b)
    assert len(matches) > 0  # random weights still match some keypoints
    # full-image coordinates inside each patch box
    assert (matches.points_a[:, 0] >= box_a[0]).all() and (matches.points_a[:, 0] < box_a[2]).all()
    assert (matches.points_a[:, 1] >= box_a[1]).all() and (matches.points_a[:, 1] < box_a[3]).all()
    assert (matches.points_b[:, 0] >= box_b[0]).all() and (matches.points_b[:, 1] < box_b[3]).all()
    assert matches.points_a.dtype == np.float64 and len(matches.scores) == len(matches)


def test_auto_falls_back_to_classical_and_says_why() -> None:
    from slerp.depth import DEPTH
    from slerp.matching import MATCHING
    from slerp.reid import REID
    from slerp.similar import SIMILAR

    cfg = load_config(DEFAULTS)
    name, reason = MATCHING.resolve("auto", cfg)
    assert name == "sift" and "lightglue unavailable: matching.lightglue_model is not set" in reason
    assert REID.resolve("auto", cfg)[0] == "geometric"
    assert SIMILAR.resolve("auto", cfg)[0] == "ncc"
    assert DEPTH.resolve("auto", cfg)[0] == "sensor"
    with pytest.raises(UserError, match="matching.lightglue_model is not set"):
        MATCHING.resolve("lightglue", cfg)


def tiny_depth_anything(folder: Path) -> Path:
    import torch
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config
    from transformers.models.dpt.image_processing_pil_dpt import DPTImageProcessorPil

    backbone = Dinov2Config(hidden_size=32, num_hidden_layers=4, num_attention_heads=2, intermediate_size=64, image_size=56,
                            patch_size=14, out_features=["stage1", "stage2", "stage3", "stage4"], reshape_hidden_states=False)
    config = DepthAnythingConfig(backbone_config=backbone.to_dict(), reassemble_hidden_size=32, neck_hidden_sizes=[8, 16, 32, 32],
                                 fusion_hidden_size=16, head_hidden_size=8, depth_estimation_type="metric", max_depth=2)
    torch.manual_seed(0)
    DepthAnythingForDepthEstimation(config).save_pretrained(folder)
    DPTImageProcessorPil(size={"height": 56, "width": 56}, keep_aspect_ratio=False, ensure_multiple_of=14).save_pretrained(folder)
    return folder


def tiny_dinov2(folder: Path) -> Path:
    import torch
    from transformers import Dinov2Config, Dinov2Model

    torch.manual_seed(0)
    Dinov2Model(Dinov2Config(hidden_size=32, num_hidden_layers=2, num_attention_heads=2, intermediate_size=64, image_size=56,
                             patch_size=14)).save_pretrained(folder)
    return folder


def test_depth_anything_fills_missing_depth_and_the_result_says_estimated(tmp_path: Path) -> None:
    import json
    import shutil

    from slerp.cli import main
    from tests.slerp.planar_scene import build_scene

    scene = tmp_path / "scene"
    build_scene(scene, "background", seed=5)
    (scene / "robot_depth.png").unlink()
    model = tiny_depth_anything(tmp_path / "depth")
    flags = ["--human-slot-mask", str(scene / "gt/human_slot.png"), "--human-object-mask", str(scene / "gt/human_object.png"),
             "--human-end-object-mask", str(scene / "gt/human_end_object.png")]
    out = tmp_path / "out"
    # 3: random weights estimate a depth on which no slot gets a transform; result.json is written either way
    assert main(["place", "--scene", str(scene), "--out", str(out), *flags, f"depth.model={model}"]) in (0, 3)
    result = json.loads((out / "result.json").read_text())
    assert result["backends"]["depth"] == "depth_anything" and result["models"]["depth"] == str(model)
    assert result["depth"] == {"estimated_frames": ["robot"], "scale": "estimated"}
    assert any("scale is estimated" in note for note in result["notes"])
    shutil.rmtree(out)
    # the estimator itself: metres at the image's size, from the model's output (random weights: max_depth * sigmoid)
    from slerp.depth import DEPTH

    cfg = load_config(DEFAULTS, None, [f"depth.model={model}"])
    depth = DEPTH.create("depth_anything", cfg).estimate(np.zeros((48, 64, 3), np.uint8))
    assert depth.shape == (48, 64) and depth.dtype == np.float32 and (depth > 0).all() and (depth <= 2.0).all()


def test_dinov2_finds_the_repeated_slots(tmp_path: Path) -> None:
    from slerp.similar import SIMILAR

    rng = np.random.default_rng(0)
    image = np.full((224, 224, 3), 128, np.uint8)
    tile = (rng.random((28, 28, 3)) * 255).astype(np.uint8)
    corners = [(28, 28), (28, 140), (140, 28), (140, 140)]  # on the 14 px patch grid
    for y, x in corners:
        image[y:y + 28, x:x + 28] = tile
    slot = np.zeros((224, 224), bool)
    slot[28:56, 28:56] = True
    cfg = load_config(DEFAULTS, None, [f"slots.model={tiny_dinov2(tmp_path / 'dinov2')}", "slots.dinov2_side=224",
                                       "slots.dinov2_threshold=0.5"])
    assert SIMILAR.resolve("auto", cfg)[0] == "dinov2"
    found = SIMILAR.create("dinov2", cfg).find(image, slot, np.zeros_like(slot))
    assert len(found) >= 3
    truth = []
    for y, x in corners[1:]:
        m = np.zeros_like(slot)
        m[y:y + 28, x:x + 28] = True
        truth.append(m)
    for m in truth:  # every other tile is found (the demonstrated slot's mask moved onto it)
        assert max((c.mask & m).sum() / (c.mask | m).sum() for c in found) > 0.7
    assert all(not (c.mask & slot).any() for c in found[:3])


def tiny_sam2_video(folder: Path, size: int = 128, seed: int = 0) -> Path:
    """A tiny Sam2VideoModel. Constraints of this implementation: the memory attention's image
    cross-attention takes 64 channels (memory_encoder_output_channels=64), object pointers split into
    more than one 64-channel token (hidden sizes 128), and no global-attention block may open a
    query-pooling stage (window 0 // stride)."""
    import torch
    from transformers import Sam2VideoConfig, Sam2VideoModel
    from transformers.models.sam2.configuration_sam2 import Sam2HieraDetConfig, Sam2VisionConfig

    hiera = Sam2HieraDetConfig(hidden_size=16, image_size=[size, size], blocks_per_stage=[1, 1, 2, 1],
                               embed_dim_per_stage=[16, 32, 64, 128], num_attention_heads_per_stage=[1, 1, 2, 2],
                               window_size_per_stage=[4, 4, 4, 4], global_attention_blocks=[3],
                               window_positional_embedding_background_size=[4, 4])
    vision = Sam2VisionConfig(backbone_config=hiera.to_dict(), backbone_channel_list=[128, 64, 32, 16],
                              backbone_feature_sizes=[[size // 4] * 2, [size // 8] * 2, [size // 16] * 2], fpn_hidden_size=128)
    config = Sam2VideoConfig(
        vision_config=vision.to_dict(), image_size=size,
        prompt_encoder_config={"hidden_size": 128, "image_size": size, "patch_size": 16, "mask_input_channels": 4},
        mask_decoder_config={"hidden_size": 128, "mlp_dim": 64, "num_attention_heads": 2, "iou_head_hidden_dim": 32},
        memory_attention_hidden_size=128, memory_attention_num_layers=1, memory_attention_feed_forward_hidden_size=64,
        memory_attention_rope_feat_sizes=[size // 16, size // 16], memory_encoder_hidden_size=128, memory_encoder_output_channels=64,
        mask_downsampler_embed_dim=128, memory_fuser_embed_dim=128, memory_fuser_intermediate_dim=64, num_maskmem=2)
    torch.manual_seed(seed)
    Sam2VideoModel(config).save_pretrained(folder)
    return folder


def test_sam2_two_frame_video_reidentifies_in_the_robot_view(tmp_path: Path) -> None:
    from slerp.reid import REID

    cfg = load_config(DEFAULTS, None, [f"reid.model={tiny_sam2_video(tmp_path / 'sam2')}"])
    name, reason = REID.resolve("auto", cfg)
    assert name == "sam2", reason
    reid = REID.create("sam2", cfg)
    rng = np.random.default_rng(0)
    human = (rng.random((90, 120, 3)) * 255).astype(np.uint8)
    robot = (rng.random((70, 100, 3)) * 255).astype(np.uint8)
    obj = np.zeros((90, 120), bool)
    obj[10:30, 10:30] = True
    slot = np.zeros((90, 120), bool)
    slot[50:80, 60:100] = True
    result = reid.reidentify(human, obj, slot, robot)
    assert result.object_mask.shape == (70, 100) and result.slot_mask.shape == (70, 100)
    assert result.object_mask.dtype == bool and 0.0 <= result.object_score <= 1.0
    assert any(note.startswith("object: SAM2") for note in result.notes) and any(note.startswith("slot: SAM2") for note in result.notes)
    only_slot = reid.reidentify(human, np.zeros_like(obj), slot, robot)
    assert not only_slot.object_mask.any() and "object: the human mask is empty" in only_slot.notes


# --- exact geometry of the learned matchers (what random weights cannot hide) ---------------------
SHIFT = (9, 13)  # image_b = image_a moved by this (x, y)


def contrasted_texture(height: int, width: int, seed: int, sigma: float = 1.0) -> np.ndarray:
    """Grey noise blurred by ``sigma`` and stretched to 0..255, as RGB uint8 (H, W, 3)."""
    import cv2

    grey = cv2.GaussianBlur(np.random.default_rng(seed).random((height, width)).astype(np.float32), (0, 0), sigma)
    grey = (grey - grey.min()) / (grey.max() - grey.min()) * 255
    return np.repeat(grey.astype(np.uint8)[..., None], 3, axis=2)


def shifted_pair(patch_w: int, patch_h: int) -> tuple[np.ndarray, tuple, np.ndarray, tuple]:
    """image_b = image_a pasted at SHIFT in a larger frame; box_b = box_a + SHIFT (identical patches)."""
    image_a = contrasted_texture(180, 200, seed=0)
    image_b = np.zeros((200, 220, 3), np.uint8)
    image_b[SHIFT[1]:SHIFT[1] + 180, SHIFT[0]:SHIFT[0] + 200] = image_a
    box_a = (20, 30, 20 + patch_w, 30 + patch_h)
    return image_a, box_a, image_b, (box_a[0] + SHIFT[0], box_a[1] + SHIFT[1], box_a[2] + SHIFT[0], box_a[3] + SHIFT[1])


def assert_in_box(points: np.ndarray, box: tuple) -> None:
    x0, y0, x1, y1 = box
    assert np.all(points[:, 0] >= x0 - 0.5) and np.all(points[:, 0] <= x1 - 0.5), (points, box)
    assert np.all(points[:, 1] >= y0 - 0.5) and np.all(points[:, 1] <= y1 - 0.5), (points, box)


def test_lightglue_matches_a_translated_copy_at_that_translation_in_sub_pixel_full_image_pixels(tmp_path: Path) -> None:
    from slerp.matching import MATCHING

    cfg = load_config(DEFAULTS, None, [f"matching.lightglue_model={tiny_lightglue(tmp_path / 'lg')}", "matching.patch_side=96"])
    image_a, box_a, image_b, box_b = shifted_pair(64, 48)  # upsampled by 1.5 onto the canvas
    matches = MATCHING.create("lightglue", cfg).match(image_a, box_a, image_b, box_b)
    assert len(matches) > 0
    assert_in_box(matches.points_a, box_a)
    assert_in_box(matches.points_b, box_b)
    # identical patches -> identical keypoints on both canvases; the same keypoint maps back exactly SHIFT apart
    same_keypoint = np.all(np.abs(matches.points_b - matches.points_a - SHIFT) < 1e-6, axis=1)
    assert same_keypoint.mean() >= 0.5
    # SuperPoint keypoints sit on canvas pixels; a full-image point is (canvas + 0.5) / 1.5 - 0.5 + box corner,
    # not rounded or truncated (the post-processor's int32 would put it off a canvas pixel)
    canvas = (matches.points_a - box_a[:2] + 0.5) * 1.5 - 0.5
    assert np.allclose(canvas, np.round(canvas), atol=1e-6)
    assert not np.allclose(matches.points_a, np.round(matches.points_a))  # sub-pixel full-image positions survive


def tiny_efficientloftr_wide(folder: Path) -> Path:
    """An EfficientLoFTR whose random coarse features are distinct enough for mutual matches: a wide init
    (else they are near-constant and the dual softmax is flat), no border removal."""
    import torch
    from transformers import EfficientLoFTRConfig, EfficientLoFTRForKeypointMatching
    from transformers.models.efficientloftr.image_processing_pil_efficientloftr import EfficientLoFTRImageProcessorPil

    config = EfficientLoFTRConfig(stage_num_blocks=[1, 1, 1, 1], out_features=[16, 16, 32, 32], hidden_size=32,
                                  num_attention_layers=1, num_attention_heads=8, coarse_matching_threshold=1e-5,
                                  coarse_matching_border_removal=0, initializer_range=0.5)
    torch.manual_seed(0)
    EfficientLoFTRForKeypointMatching(config).save_pretrained(folder)
    EfficientLoFTRImageProcessorPil(size={"height": 128, "width": 128}).save_pretrained(folder)
    return folder


def test_efficientloftr_pairs_each_coarse_match_with_its_own_partner(tmp_path: Path) -> None:
    """Image b is image a with its top and bottom halves swapped (on the 8 px coarse grid), so every match
    moves by 64 px vertically and changes the cells' row-major order. transformers 5.27's forward and
    post-processor join two different matches in that case (measured: 0 of 18 matches right); here the
    pairs come from the coarse output's own rows."""
    from slerp.matching import MATCHING

    cfg = load_config(DEFAULTS, None, [f"matching.efficientloftr_model={tiny_efficientloftr_wide(tmp_path / 'el')}",
                                       "matching.patch_side=128"])
    image_a = contrasted_texture(128, 128, seed=0)
    image_b = np.concatenate([image_a[64:], image_a[:64]], axis=0)
    box = (0, 0, 128, 128)
    matches = MATCHING.create("efficientloftr", cfg).match(image_a, box, image_b, box)
    assert len(matches) >= 8  # measured: 16
    assert_in_box(matches.points_a, box)
    assert_in_box(matches.points_b, box)
    expected = matches.points_a.copy()
    expected[:, 1] = np.where(expected[:, 1] >= 64, expected[:, 1] - 64, expected[:, 1] + 64)
    right = np.all(np.abs(matches.points_b - expected) <= 1.0 + 1e-6, axis=1)
    assert right.mean() >= 0.9  # measured: all within 1 px


def test_efficientloftr_matches_lie_in_the_boxes_near_the_translation(tmp_path: Path) -> None:
    from slerp.matching import MATCHING

    cfg = load_config(DEFAULTS, None, [f"matching.efficientloftr_model={tiny_efficientloftr_wide(tmp_path / 'el')}",
                                       "matching.patch_side=128"])
    image_a, box_a, image_b, box_b = shifted_pair(64, 48)  # upsampled by 2 onto the canvas
    matches = MATCHING.create("efficientloftr", cfg).match(image_a, box_a, image_b, box_b)
    assert len(matches) >= 4  # measured: 8
    assert_in_box(matches.points_a, box_a)
    assert_in_box(matches.points_b, box_b)
    # identical canvases: each cell pairs with itself and the fine stages land within 1 full px of SHIFT
    # (measured: 0.5 px); a wrong box offset or scale in the mapping back misses by >= 9 px
    assert np.all(np.abs(matches.points_b - matches.points_a - SHIFT) <= 1.0 + 1e-6)


def test_efficientloftr_fine_stage_one_picks_the_best_window_pixel_pair() -> None:
    """Hand-built windows: the features of image-0 pixel 5 and image-1 pixel 10 are the only alike pair
    (transformers 5.27 gives every point window pixel 0's offset and softmaxes over the matches)."""
    from types import SimpleNamespace

    import torch

    from slerp.matching.efficientloftr import coarse_pairs, refine_pairs

    kernel, channels, slice_dim = 4, 12, 4
    area = kernel * kernel
    window_0 = torch.zeros(1, area, channels)
    window_1 = torch.zeros(1, (kernel + 2) ** 2, channels)
    window_0[0, 5, 0] = 10.0  # image-0 window pixel 5 = (x 1, y 1)
    ringed = (10 // kernel + 1) * (kernel + 2) + (10 % kernel + 1)  # image-1 pixel 10 = (x 2, y 2) in the ringed window
    window_1[0, ringed, 0] = 10.0
    corners = torch.tensor([[[16.0, 8.0]], [[40.0, 24.0]]])  # (2, M=1, 2)
    cfg = SimpleNamespace(fine_matching_slice_dim=slice_dim, fine_matching_regress_temperature=10.0)
    points = refine_pairs(cfg, window_0, window_1, corners)
    # offsets are (index - kernel // 2 + 0.5); stage 2 sees zero features -> a flat 3 x 3 -> no shift
    assert torch.allclose(points[0, 0], torch.tensor([16.0 + 1 - 1.5, 8.0 + 1 - 1.5]))
    assert torch.allclose(points[1, 0], torch.tensor([40.0 + 2 - 1.5, 24.0 + 2 - 1.5]))
    # row 0 of the model's coarse output holds, at image-1 cell j, its image-0 cell: pairs are (row0[j], j)
    cells_0, cells_1, scores = coarse_pairs(torch.tensor([[-1, 3, -1, 0], [3, -1, -1, 1]]),
                                            torch.tensor([[0.0, 0.7, 0.0, 0.9], [0.9, 0.0, 0.0, 0.7]]))
    assert cells_0.tolist() == [3, 0] and cells_1.tolist() == [1, 3] and np.allclose(scores, [0.7, 0.9])


def test_relative_depth_models_give_scale_over_inverse_depth_and_metric_ones_metres() -> None:
    from transformers import DepthAnythingConfig, DPTConfig, ZoeDepthConfig

    from slerp.depth.depth_anything import is_relative, prediction_to_metres

    assert is_relative(DepthAnythingConfig()) and is_relative(DPTConfig())  # DPT has no depth_estimation_type
    assert not is_relative(DepthAnythingConfig(depth_estimation_type="metric")) and not is_relative(ZoeDepthConfig())
    prediction = np.array([[2.0, 4.0], [0.0, 1e-6]], np.float32)
    metres = prediction_to_metres(prediction, relative=True, scale_m=3.0)
    assert metres.dtype == np.float32
    assert np.allclose(metres, [[1.5, 0.75], [0.0, 0.0]])  # 0 and < 1e-3 x max have no depth
    assert np.allclose(prediction_to_metres(prediction, relative=False, scale_m=3.0), [[6.0, 12.0], [0.0, 3e-6]])
