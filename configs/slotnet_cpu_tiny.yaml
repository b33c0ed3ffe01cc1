# The CPU recipe: a tiny Slot-Net trained from scratch on 2 CPU cores (README "The CPU workflow"):
#   datagen build --task all --config configs/datagen_cpu_tiny.yaml --out D workers=2
#   train slotnet --config configs/slotnet_cpu_tiny.yaml data.train=D data.val=D output_dir=R
# 192 px input, ViT patch 16 (12 x 12 tokens), 48 x 48 logits, 2400 steps; 1 compute thread + 1 loader worker;
# the fusion prompt projection (slotnet/prompt_fusion.py).
# Chosen by ablation on the photographic dev set (benchmarks/devset/): 128 px for 3600
# steps beat 256 px for 1200 steps (equal wall time) on video-style pairs (40.3 vs 34.0 IoU), lost on
# removal-style ones (52.0 vs 55.1); lr 3e-4 left the model at empty predictions for 1000+ steps,
# lr 2e-3 ended 3.7 points lower on its own val split; 4800 steps beat 3600 by 3.1 on video pairs.
# Tried at 2400 steps against the 128 px config at 2400 (docs/results.md), none kept: data.framing=change,
# data.augment.reverse=0.3 and 31 % scene3d samples moved the 3-D human frames' crop IoU by +0.3 / +0.4 / +0.9
# and cost dev set 2 (removal / video) -3.2 / +2.3 (on its crop), -2.7 / -0.5, -1.8 / -2.5.
# Only what differs from train/defaults.yaml is listed (preset tiny, batch 8, Dice + CE are the defaults).
output_dir: runs/slotnet_cpu_tiny
data:
  # Trained (and validated) on the crop around the changed region the object arrived in (slotnet.framing's
  # arrival crop, also what slotnet predict / evaluate and slerp then frame pairs with: config.json's framing).
  # Against the same data, seed and steps on the whole triplet (the 9eb198e fresh-clone run): dev set 2
  # removal / video 50.1 / 41.4 (whole frame) -> 65.5 / 57.2 (arrival crop; 63.6 / 41.0 on the whole frame),
  # 3-D human frames of two tuning seeds 52.8 -> 53.5 (both on the arrival crop; 30.0 on the change crop before).
  framing: arrival
  # A training crop that misses the slot (the arrival region not found, or the departure taken for it: 38 % of
  # the scene3d items fell back to the whole 256 px frame) is replaced by the crop around the slot and the object
  # in END. Same data, seed and steps (unrefined masks): 3-D human frames of two tuning seeds 51.0 -> 57.0, dev set
  # 2 removal / video 65.5 / 57.0 -> 68.3 / 59.0.
  framing_miss: slot
  num_workers: 1
  cache_mb: 2048                  # ~6,470 decoded 192 px train samples are ~1.7 GB: later epochs skip JPEG decoding
  val_max_samples: 256
  augment:
    vflip: 0.5
    brightness: 0.25
    contrast: 0.25
    saturation: 0.25
    hue_deg: 10.0
    pair_prob: 0.5
    pair_gain: 0.08
    pair_offset: 8.0
    pair_noise: 2.0
model:
  image_size: 192                 # 128 -> 192 px at 2400 steps (15.3 min wall at load 3-4): 3-D human frames
                                  # 6.8 -> 15.5 whole frame, 24.5 -> 30.1 change crop; dev set 2 47.9 / 34.3 -> 52.2 / 39.7;
                                  # above the 128 px recipe at 4800 steps too (10.7 / 29.0; 50.0 / 39.1; one seed each)
  prompt: signed                  # colour end - start keeps which blob left and which arrived: +4.7 removal / +3.8 video
                                  # on the hard dev set, +4.0 own val IoU (one seed each); the paper's gray |diff| is `diff`
  prompt_projection: fusion       # + two 3x3 convs on [start, prompt] embeddings (SAM's decoder only adds them): on the
                                  # 3-D human frames' change crop 29.8 -> 38.8 (48 tuning scenes; predicted pixels on the
                                  # object's start place 39 -> 24 %), dev set 2 52.1 / 38.1 -> 53.7 / 47.3; +7.6 % step time
loss:
  resolution: input               # the input size: small slots cover too few cells of the logit grid
train:
  max_steps: 2400                # at 192 px a step costs ~2x one at 128 px: 2400 steps fit where 4800 did
  lr: 1.0e-3
  lr_warmup_steps: 100
  mixed_precision: "no"
  cpu: true
  threads: 1                      # 1 compute thread + 1 loader worker = the 2 cores (2 threads + a worker oversubscribe)
  checkpoints_total_limit: 2
  log_steps: 50
  image_steps: 500
