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
    assert REID.resolve("auto", cfg)[0] == "classical"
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

    from slerp.benchmark import build_scene
    from slerp.cli import main

    scene = tmp_path / "scene"
    build_scene(scene, "background", seed=5)
    (scene / "robot_depth.png").unlink()
    model = tiny_depth_anything(tmp_path / "depth")
    flags = ["--human-slot-mask", str(scene / "gt/human_slot.png"), "--human-object-mask", str(scene / "gt/human_object.png"),
             "--human-end-object-mask", str(scene / "gt/human_end_object.png")]
    out = tmp_path / "out"
    assert main(["place", "--scene", str(scene), "--out", str(out), *flags, f"depth.model={model}"]) == 0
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


def tiny_sam2_video(folder: Path, size: int = 128) -> Path:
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
    torch.manual_seed(0)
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
