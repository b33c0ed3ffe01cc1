# datagen defaults. Every key here can be set from a YAML file (--config) or as a dotted override
# on the command line (canvas.size=512). Keys not listed here are rejected.
seed: 0
num_sources: 8            # object-centric images per task
per_slot: 4               # augmentations per filled slot (the paper uses 100)
slots_per_source: null    # at most this many filled slots of each source make triplets (a seeded choice); null = all.
                          # Balances tasks (an egg carton has 12 slots, a coaster 1) and trades repeats for variety
workers: 1                # processes on this machine (ranks across machines come from accelerate/RANK)
ranks:
  timeout_s: 600          # rank 0 gives up on a rank whose heartbeat has not changed for this long (a rerun resumes)
source:
  backend: auto           # auto | procedural | coco | scene3d
  mix: null               # or a list: several sources in one build, e.g.
                          #   - {backend: procedural, weight: 0.85}
                          #   - {backend: scene3d, weight: 0.15, scene3d_fill: [0.3, 0.9], canvas: {scale: [1.0, 1.0]}}
                          # each task's num_sources items are shared out by weight (procedural | scene3d; source.backend
                          # stays auto); an entry's other keys override source.* (and, under canvas, canvas.* but size)
                          # for its items only (datagen/pipeline/source_mix.py)
  mix_entry:              # what each source.mix entry starts from (its own keys win); it must name its backend
    backend: procedural
    weight: 1.0           # > 0; only the ratios count (equal weights: equal shares)
  coco: null              # COCO annotations json (datagen build --source coco:FILE)
  images: null            # image folder of the COCO source (--images DIR)
  size: 384               # procedural renders: long side of the object-centric image, px
  # procedural renders, domain randomization (datagen/render/randomize.py):
  perspective_deg: 35.0   # camera tilt off the drawn view, uniform in [0, r] deg (top views: off top-down; front views: half)
  focal: [0.9, 2.5]       # focal length range in units of the render's long side (small = strong perspective)
  texture_prob: 0.5       # share of placement-object surfaces with a photo-statistics texture (noise, wood, stone, fabric, paper, print)
  pick_texture_prob: 0.3  # share of pick objects with a texture / print overlay
  specular_gain: [0.5, 2.0]  # range of a multiplier of every material's specular highlight
  # scene3d renders (datagen/sources/scene3d.py):
  scene3d_fill: null      # [lo, hi]: the camera zooms so the tray and the object's start place cover this share of
                          # the frame AREA (as canvas.fill frames the 2-D sources); null = the whole camera frame
  scene3d_start_in_slot: 0.0  # share of scene3d pairs whose pick object starts in another empty slot (else on the table)
splits:
  val: 0.1                # fraction of SOURCE images (never of triplets) in val
  test: 0.1
shards:
  max_samples: 200        # triplets per shard
  jpeg_quality: 95        # START / END JPEGs when canvas.photometric_jitter is off (on: the camera's JPEG is stored)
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
  scale: [0.15, 0.8]      # placed crop long side as a fraction of the canvas side (small to frame-filling placement objects)
  fill: null              # [lo, hi]: instead of scale, the placement object's bounding box covers this share of the
                          # canvas AREA (the crop around it may leave the frame; the object stays inside the margin)
  rotation_deg: 30.0      # rotation uniformly in [-r, r]
  margin: 0.02            # keep the placed crop this fraction of the side inside the canvas
  # style (datagen/canvas/style.py apply_style); each sample's json says "style": "removal" | "video"
  video_fraction: 0.5     # share of video-style triplets: the pick object also lies elsewhere in START
  video_where:            # where it lies then (relative weights; the drawn place first, the others as fallbacks)
    table: 0.35           #   on the free table
    placement: 0.2        #   lying on the placement object, away from the target slot
    other_slot: 0.15      #   in another slot (END shows that slot emptied: the object came from there; true-start sources)
    frame_edge: 0.3       #   half out of view at the frame edge (as held by a hand coming in)
  clutter_copies: [0, 2]  # copies of the pick object on the free table, in START and END alike
  clutter_placements: [0, 1]  # smaller copies of the placement object on the free table, in START and END alike
  # the scene's light, the same on START and END
  light_gradient: 0.35    # amplitude of a smooth lighting gradient over the frame (0: off)
  shadow_prob: 0.35       # probability of a soft cast shadow across the frame
  glare_prob: 0.25        # probability of specular glare spots
  defocus_prob: 0.25      # probability of defocus blur
  defocus_max: 0.006      # its largest Gaussian sigma, as a fraction of the canvas side
  # the camera, drawn independently for START and END (neither frame is the clean one)
  motion_blur_prob: 0.2   # probability of motion blur, per frame
  motion_blur_max: 0.02   # its longest streak, as a fraction of the canvas side
  photometric_jitter: true     # exposure, white balance, sensor noise and JPEG differences, per frame:
  jitter_exposure: 0.1         #   gain in [1 - e, 1 + e]
  jitter_white_balance: 0.04   #   per-channel gain in [1 - w, 1 + w]
  jitter_noise: 4.0            #   Gaussian noise sigma up to this, grey levels (drawn on a 0.25 grid)
  jitter_jpeg: [60, 95]        #   the camera's JPEG, at a quality in this range: the stored bytes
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
  # procedural backgrounds, domain randomization (datagen/outpaint/procedural.py):
  work_side: 512          # the background is drawn at min(canvas.size, this) px and upsampled
  texture_prob: 0.6       # share of tables (and walls, textured distractors) with a photo-statistics texture instead of the named surface
  distractors: [1, 6]     # distractor objects on the table (cups, books, printed sheets, mats, pens, ...)
  clutter_near: 0.5       # share of distractors allowed right beside (and under) the placed object: sharp edges and colours near the slot
