# A tiny Slot-Net trained from scratch on 2 CPU cores in about 13 minutes (README "train slotnet").
#   datagen build --task all --out data/slots canvas.size=256 "canvas.scale=[0.5,0.8]" num_sources=6 per_slot=2
#   train slotnet --config configs/slotnet_cpu_tiny.yaml data.train=data/slots data.val=data/slots output_dir=runs/cpu_tiny
# 256 px input, ViT patch 16 (16 x 16 tokens), 64 x 64 logits; 1 compute thread + 1 loader worker.
# 256 px beat 128 px at equal steps on the cross-domain dev set (600 steps, 2 seeds x 2 prompts: IoU 41.3 vs 35.9,
# removal 51.3 vs 42.3); a 256 px step costs ~4-6x a 128 px one, so 1200 steps (est. 13-16 min at the 12.9-13.2 samples/s of benchmarks/train_throughput.py; not timed end to end).
# (The figures below are of the former 128 px / 3600-step recipe.)
# Measured (unloaded 2-core machine): 3600 steps in 13m18s; held-out test split IoU 53.7 vs image-diff 31.1.
# Unseen tasks (benchmarks/heldout_unseen_tasks.sh): IoU 51.1 / 58.6 vs image-diff 23.3 / 27.8 (same / plain style).
output_dir: runs/slotnet_cpu_tiny
data:
  num_workers: 1
  shuffle_buffer: 256
  shuffle_initial: 64
  val_max_samples: 256
  augment:
    hflip: 0.5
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
  preset: tiny
  image_size: 256
  init_from: null
  prompt: diff
  train_parts: [vision_encoder, mask_decoder]
loss:
  resolution: input               # small slots cover too few cells of the 64 x 64 logit grid
train:
  max_steps: 1200
  batch_size: 8
  lr: 1.0e-3
  weight_decay: 0.01
  max_grad_norm: 1.0
  lr_scheduler: cosine
  lr_warmup_steps: 100
  mixed_precision: "no"
  cpu: true
  threads: 1                      # 1 compute thread + 1 loader worker = the 2 cores (2 threads + a worker oversubscribe)
  checkpointing_steps: 500
  checkpoints_total_limit: 2
  validation_steps: 500
  log_steps: 50
  image_steps: 500
