# A tiny Slot-Net trained from scratch on 2 CPU cores in about 13 minutes (README "train slotnet").
#   datagen build --task all --out data/slots canvas.size=256 "canvas.scale=[0.5,0.8]" num_sources=6 per_slot=2
#   train slotnet --config configs/slotnet_cpu_tiny.yaml data.train=data/slots data.val=data/slots output_dir=runs/cpu_tiny
# 128 px input, ViT patch 16 (8 x 8 tokens), 32 x 32 logits; 1 compute thread + 1 loader worker.
# Measured (unloaded 2-core machine): 3600 steps in 13m18s; held-out test split IoU 53.7 vs image-diff 31.1.
# Unseen tasks (benchmarks/heldout_unseen_tasks.sh): IoU 51.1 / 58.6 vs image-diff 23.3 / 27.8 (same / plain style).
# Only what differs from train/defaults.yaml is listed (preset tiny, batch 8, Dice + CE are the defaults).
output_dir: runs/slotnet_cpu_tiny
data:
  num_workers: 1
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
  image_size: 128
loss:
  resolution: input               # 128 x 128: small slots cover too few cells of the 32 x 32 grid
train:
  max_steps: 3600
  lr: 1.0e-3
  lr_warmup_steps: 100
  mixed_precision: "no"
  cpu: true
  threads: 1                      # 1 compute thread + 1 loader worker = the 2 cores (2 threads + a worker oversubscribe)
  checkpoints_total_limit: 2
  log_steps: 50
  image_steps: 500
