# datagen settings of the CPU recipe, to go with configs/slotnet_cpu_tiny.yaml:
#   datagen build --task all --config configs/datagen_cpu_tiny.yaml --out D workers=2
#   train slotnet --config configs/slotnet_cpu_tiny.yaml data.train=D data.val=D output_dir=R
# Every other key keeps its datagen/defaults.yaml value: the domain randomization (textures,
# perspective up to 35 deg, clutter, cast shadows, glare, blur, per-frame camera effects), half
# video-style pairs (the pick object on the table, on the placement object, in another slot or at
# the frame edge in START) and half removal-style ones.
#
# Sizes: 59 tasks x 40 items (32 procedural renders x 2 filled slots, 8 scene3d frames x 1 slot) x 1
# augmentation: 3,576 triplets, every one from its own render and placement (variety beats repeats).
# Per task 2 items go to val and 2 to test: ~180 triplets each (< 256: the training loop validates on
# all of val, so its IoU is the one `slotnet evaluate --split val` gives) and ~3,200 to train (about
# 6 epochs of the recipe's 2,400 steps x 8 samples).
# Chosen on the photographic dev set (benchmarks/devset/): slots_per_source 2 +
# canvas.fill beat every slot of 20 renders with the crop scale [0.4, 0.95] by 10 / 5 IoU points
# (removal / video).
num_sources: 40
per_slot: 1
# At most 2 filled slots per render: a 12-slot egg carton does not make 12 near-identical
# triplets of small slots for every one of a coaster (median slot 0.75 -> 1.7 % of the frame).
slots_per_source: 2
source:
  size: 256               # the placed object is at most ~0.9 x 256 px wide: more resolution would be thrown away
  # 20 % of each task's items are 3-D placement scenes (the renderer of `slerp benchmark`: perspective
  # trays with cavities, the object elsewhere on the table at the start, light and camera changes),
  # framed as canvas.fill frames the renders and taken by the canvas as they are: 472 of 3,576 triplets.
  # Against the same build without them (same training seed and steps): photographic dev set 2
  # +0.9 removal / +2.5 video, 3-D benchmark human frames +4.6 whole frame / +3.7 on the change crop
  # (docs/results.md). The 38 % hand-made mix of an earlier recipe cost the dev set 5 points.
  mix:
    - {backend: procedural, weight: 0.8}
    - backend: scene3d
      weight: 0.2
      scene3d_fill: [0.3, 0.9]
      canvas: {scale: [1.0, 1.0], fill: null, rotation_deg: 0.0, margin: 0.0, video_fraction: 0.0,
               clutter_copies: [0, 0], clutter_placements: [0, 0]}
splits:
  val: 0.05
  test: 0.05
canvas:
  size: 256               # the loader letterboxes to the model's input side
  # The placement object's bounding box covers 15-80 % of the frame's area (the crop around it
  # may leave the frame). The crop-scale default ([0.15, 0.8] of the side) makes the median slot
  # 0.5 % of the frame, and the tiny model sat at "predict nothing" for 1000+ steps (measured).
  fill: [0.15, 0.8]
