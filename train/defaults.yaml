# train defaults. Every key here can be set from a YAML file (--config) or as a dotted override on
# the command line (train.lr=3e-4). Keys not listed here are rejected. The resolved config is
# written to <output_dir>/config.yaml.
seed: 0
output_dir: runs/slotnet          # checkpoint-{step}/, best/, final/, logs/ (tensorboard), config.yaml
data:
  train: null                     # datagen output folder (its manifest's train split), a glob, or a list of shards
  val: null                       # same; a folder uses its manifest's val split; null = no validation
  train_split: train              # which manifest split data.train uses when it is a datagen folder
  val_split: val
  num_workers: 2                  # DataLoader workers per process (0 = load in the training process)
  prefetch_factor: 2              # batches prefetched per worker
  shuffle_buffer: 256             # samples in each stream's shuffle buffer
  shuffle_initial: 64             # samples buffered before the first one is yielded
  cache_mb: 0                     # keep decoded, letterboxed samples in memory, up to this many MB per
                                  # stream (each worker); later epochs skip decoding. 0 = off; unused with augment.scale zoom
  reseed_steps: null              # restart every data stream from a seed derived from (seed, rank, stream, segment)
                                  # every this many steps; null = checkpointing_steps (so resuming from a
                                  # checkpoint needs no replay)
  val_max_samples: null           # validate on the first N val samples, all processes together (null = the whole split)
  framing: none                   # none: the whole triplet | change: the crop around the start/end change, as
                                  # `slotnet predict --crop change` frames a pair (slotnet/defaults.yaml framing) |
                                  # arrival: the crop around the changed region the object arrived in (--crop
                                  # arrival); validation predicts on the same crop
  framing_miss: keep              # a training crop that misses the slot (under 90 % of it inside, or no change found):
                                  # keep: train on it as inference frames it | slot: the crop around the slot and
                                  # the object in END instead (train.decoding.framed_triplet); validation keeps its crop
  framing_departure: 0.0          # with framing arrival: this share of the pairs with two changed regions is trained on
                                  # the crop around the one the object did not arrive in (the departure), the slot's
                                  # part of it as the target: the crop framing.vote also shows the model at inference
  augment:
    hflip: 0.5                    # probability of a horizontal flip (the same for start, end and mask)
    vflip: 0.0
    brightness: 0.2               # colour jitter, the same for start and end: factor in [1-b, 1+b]
    contrast: 0.2
    saturation: 0.2
    hue_deg: 0.0                  # hue shift in [-h, h] degrees
    scale: [1.0, 1.0]             # random zoom (crop of the canvas) as a fraction of the side; [1,1] = off
    # Camera differences between the frames, drawn INDEPENDENTLY for start and end (the only
    # augmentation that is not shared): with probability pair_prob, x * U(1 +- pair_gain)
    # + U(+-pair_offset) + N(0, pair_noise^2) on the 0-255 scale. Robustness to exposure and noise.
    pair_prob: 0.0
    pair_gain: 0.0
    pair_offset: 0.0
    pair_noise: 0.0
    reverse: 0.0                  # probability that a removal-style triplet (json style: removal) is played
                                  # backwards: START and END swapped, an empty target (an object leaving is no slot)
model:
  preset: tiny                    # tiny | vit_b | vit_l | vit_h
  image_size: null                # square input side; null = the preset's (random init only)
  patch_size: null                # ViT patch side; null = the preset's (random init only)
  global_attention: null          # true: every ViT layer attends globally (no windows); null = the preset's (random init only)
  rel_pos: null                   # false: no relative position bias in ViT attention (the fast SDPA kernel); null = the preset's
  init_from: null                 # null (random init) | SAM source (HF folder or segment-anything .pth) | Slot-Net folder
  prompt: diff                    # diff (gray |start - end|) | end | signed (colour end - start) | diff_end ([diff, gray end, gray start])
  prompt_projection: linear       # linear (identity-init 1x1 conv on the prompt embedding) | none | fusion (linear + two
                                  # 3x3 convs on [start, prompt] embeddings, zero-init: mixes where START shows the object)
                                  # (random init or SAM weights; a Slot-Net model.init_from must have the same)
  train_parts: [vision_encoder, mask_decoder]   # everything else (prompt encoder, IoU head, unused tokens) frozen
  gradient_checkpointing: false
loss:
  dice_weight: 1.0
  bce_weight: 1.0
  dice_eps: 1.0                   # smoothing of the soft Dice (SAM: 1); small slots on a coarse grid want less
  resolution: low                 # low: at the low-res logit grid (4 x embedding grid, target area-downsampled)
                                  # input: logits upscaled bilinearly to image_size, nearest-resized mask
  change_negative_weight: 0.0     # BCE weight 1 + w on pixels that changed between START and END but are no slot
                                  # (in a video-style pair: where the object lay at the start); 0 = plain BCE
  change_negative_ramp_steps: 0   # the weight rises linearly from 0 to change_negative_weight over these first steps
                                  # (0 = the full weight from step 1): the model first learns where the change is
train:
  max_steps: 1000                 # optimizer steps (iteration based)
  batch_size: 8                   # per process, per micro-batch
  gradient_accumulation_steps: 1
  lr: 1.0e-4
  weight_decay: 0.01
  betas: [0.9, 0.999]
  max_grad_norm: 1.0              # 0 or null = no clipping
  lr_scheduler: cosine            # cosine | constant (both after linear warmup)
  lr_warmup_steps: 50
  min_lr_ratio: 0.0               # cosine floor as a fraction of train.lr
  mixed_precision: auto           # auto (bf16 on GPU, fp16 on a GPU without bf16, no on CPU) | no | bf16 | fp16
  cpu: false                      # force CPU even when a GPU is visible
  threads: null                   # torch intra-op threads per process (null = torch's default)
  checkpointing_steps: 500        # accelerator.save_state to checkpoint-{step} every N steps
  checkpoints_total_limit: 3      # keep at most this many checkpoint-* folders (null = all)
  resume: null                    # null | latest | path to a checkpoint-{step} folder
  validation_steps: 500           # validate on data.val every K steps (and at the end)
  log_steps: 10                   # scalars to tensorboard every this many steps
  image_steps: 200                # a start | prompt | prediction | ground truth image every M steps (0 = never)
  log_with: tensorboard           # any accelerate tracker (tensorboard, wandb, mlflow, ...), a comma list, all | none
  progress: true                  # a step bar with ETA on stderr, main process only (`train slotnet --quiet`: false)
  record_keys: false              # append every consumed sample key to <output_dir>/keys/rank-{r}.txt (data audit)
