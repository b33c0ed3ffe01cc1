# The paper's recipe (SLeRP, supplementary "Additional Implementation Details / Slot-Net"):
# "We follow SAM's training recipe for finetuning the ViT-based encoder using a combination of Dice
# Loss and Cross-Entropy Loss. We train the model on an A100 GPU for 72K iterations. We use a
# learning rate of 1e-5 with a batch size of 8."  (bf16 on a GPU here: train.mixed_precision auto.)
# Only what differs from train/defaults.yaml is listed, plus the paper's values with their source.
#   train slotnet --config configs/slotnet_vit_b.yaml model.init_from=sam_vit_b_01ec64.pth \
#       data.train=data/slots data.val=data/slots output_dir=runs/vit_b
# Multi-GPU: accelerate launch --num_processes 8 -m train slotnet --config ... train.batch_size=1
# (batch is per process: keep batch_size x processes x gradient_accumulation_steps = 8).
# model.init_from is REQUIRED in practice: SAM ViT-B (HF folder, hub cache id, or original .pth).
# model.gradient_checkpointing=true cuts a ViT-B step from 19.4 to 8.3 GB of memory.
output_dir: runs/slotnet_vit_b
data:
  num_workers: 8
  prefetch_factor: 4
  shuffle_buffer: 1000
  shuffle_initial: 200
model:
  preset: vit_b
loss:                             # paper: Dice + cross-entropy (SAM's recipe), equal weights
  dice_weight: 1.0
  bce_weight: 1.0
train:
  max_steps: 72000                # paper: 72K iterations
  batch_size: 8                   # paper: batch size 8 (in total: see Multi-GPU above)
  lr: 1.0e-5                      # paper: learning rate 1e-5
  lr_scheduler: constant
  lr_warmup_steps: 250
  checkpointing_steps: 2000
  validation_steps: 2000
  log_steps: 50
  image_steps: 1000
