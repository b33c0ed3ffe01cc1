# A tiny Slot-Net trained from scratch on 2 CPU cores in <= 15 minutes (see README "train slotnet").
#   datagen build --task all --out data/slots canvas.size=256 ...
#   train slotnet --config configs/slotnet_cpu_tiny.yaml data.train=data/slots data.val=data/slots output_dir=runs/cpu_tiny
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
model:
  preset: tiny
  image_size: 128
  init_from: null
  prompt: diff
  train_parts: [vision_encoder, mask_decoder]
loss:
  resolution: low
train:
  max_steps: 3000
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
