# The paper's recipe (SLeRP, supplementary): SAM ViT-B fine-tuned as Slot-Net with Dice + CE,
# AdamW, lr 1e-5, batch 8, 72K iterations, on an A100 (bf16 here).
#   train slotnet --config configs/slotnet_vit_b.yaml model.init_from=sam_vit_b_01ec64.pth \
#       data.train=data/slots data.val=data/slots output_dir=runs/vit_b
# Multi-GPU: accelerate launch --num_processes 8 -m train slotnet --config ... train.batch_size=1
# (batch is per process: keep batch_size x processes x gradient_accumulation_steps = 8).
output_dir: runs/slotnet_vit_b
data:
  num_workers: 8
  prefetch_factor: 4
  shuffle_buffer: 1000
  shuffle_initial: 200
  augment:
    hflip: 0.5
    brightness: 0.2
    contrast: 0.2
    saturation: 0.2
model:
  preset: vit_b
  init_from: null                 # REQUIRED in practice: SAM ViT-B (HF folder, hub cache id, or original .pth)
  prompt: diff
  train_parts: [vision_encoder, mask_decoder]
  gradient_checkpointing: false   # true cuts a ViT-B step from 19.4 to 8.3 GB of memory
loss:
  dice_weight: 1.0
  bce_weight: 1.0
  resolution: low                 # 256 x 256 logits for ViT-B
train:
  max_steps: 72000
  batch_size: 8
  gradient_accumulation_steps: 1
  lr: 1.0e-5
  weight_decay: 0.01
  max_grad_norm: 1.0
  lr_scheduler: constant
  lr_warmup_steps: 250
  mixed_precision: auto           # bf16 on GPU (fp32 on CPU)
  checkpointing_steps: 2000
  checkpoints_total_limit: 3
  validation_steps: 2000
  log_steps: 50
  image_steps: 1000
