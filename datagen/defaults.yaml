# datagen defaults. Every key here can be set from a YAML file (--config) or as a dotted override
# on the command line (canvas.size=512). Keys not listed here are rejected.
seed: 0
num_sources: 8            # object-centric images per task
per_slot: 4               # augmentations per filled slot (the paper uses 100)
workers: 1                # processes on this machine (ranks across machines come from accelerate/RANK)
ranks:
  timeout_s: 600          # rank 0 gives up on a rank whose heartbeat has not changed for this long (a rerun resumes)
source:
  backend: auto           # auto | procedural | coco
  coco: null              # COCO annotations json (datagen build --source coco:FILE)
  images: null            # image folder of the COCO source (--images DIR)
  size: 384               # procedural renders: long side of the object-centric image, px
splits:
  val: 0.1                # fraction of SOURCE images (never of triplets) in val
  test: 0.1
shards:
  max_samples: 200        # triplets per shard
  jpeg_quality: 95
removal:
  backend: auto           # auto | oracle | opencv | sdxl | lama
  model: null             # SDXL inpainting: local folder or hub id (diffusers/stable-diffusion-xl-1.0-inpainting-0.1)
  vae: null               # optional VAE folder/id (madebyollin/sdxl-vae-fp16-fix for fp16)
  steps: 30
  strength: 0.99
  guidance: 7.5
  dilate_px: 9
  feather_px: 7
  prefill: opencv         # none | opencv | lama: fill the hole before diffusion
  fallback: opencv        # none | opencv | lama: second round when the object is still there
  lama_model: null        # big-lama TorchScript file (.pt)
  residual_threshold: 0.8 # similarity to the original object patch above which removal "failed"
  dtype: auto             # auto | fp32 | bf16 | fp16
  device: auto            # auto | cpu | cuda | cuda:N
  batch_size: 1           # units per pipeline call
  max_side: 1024          # sdxl: crops with a longer side are inpainted downscaled to this (0: never); pixels outside the hole stay exact
prompts:
  backend: auto           # auto | template | llama
  model: null             # causal LM folder or hub id (a Llama chat model)
  granularity: source     # task | source: one scene dict per task or per object-centric image
  variants: 4             # prompt variants per granularity unit; augmentation i uses variant i % variants
  max_attempts: 3         # LLM tries (new seed each) before falling back to the template
  max_new_tokens: 256
  min_new_tokens: 0
  temperature: 0.8
  dtype: auto
  device: auto
canvas:
  size: 1024
  scale: [0.3, 0.6]       # placed crop long side as a fraction of the canvas side
  rotation_deg: 30.0      # rotation uniformly in [-r, r]
  margin: 0.02            # keep the placed crop this fraction of the side inside the canvas
  pick_object_in_start: false  # also put the pick object elsewhere on the table in START (as in a real video)
  photometric_jitter: false    # small brightness / noise / JPEG differences between start and end
outpaint:
  backend: auto           # auto | procedural | sdxl
  model: null             # SDXL base for pass 1 (SG161222/RealVisXL_V4.0)
  controlnet_inpaint: null  # destitech/controlnet-inpaint-dreamer-sdxl
  controlnet_depth: null    # diffusers/controlnet-zoe-depth-sdxl-1.0
  depth_model: null         # Intel/zoedepth-nyu-kitti (transformers ZoeDepthForDepthEstimation)
  refine_model: null        # SDXL inpainting for pass 2 (often the same as removal.model)
  vae: null                 # optional VAE for both passes (madebyollin/sdxl-vae-fp16-fix for fp16)
  steps: 30
  guidance: 6.5
  inpaint_scale: 0.5      # controlnet conditioning scale of the inpaint ControlNet
  depth_scale: 0.8
  inpaint_guidance_end: 0.8
  depth_guidance_end: 0.8
  refine_strength: 0.3
  refine_blur_px: 21
  dtype: auto
  device: auto
  batch_size: 1
