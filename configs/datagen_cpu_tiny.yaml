# datagen settings of the CPU recipe, to go with configs/slotnet_cpu_tiny.yaml:
#   datagen build --task all --config configs/datagen_cpu_tiny.yaml --out D workers=2
#   train slotnet --config configs/slotnet_cpu_tiny.yaml data.train=D data.val=D output_dir=R
# Every other key keeps its datagen/defaults.yaml value: the domain randomization (textures,
# perspective up to 35 deg, clutter, cast shadows, glare, blur, per-frame camera effects), half
# video-style pairs (the pick object on the table, on the placement object, in another slot or at
# the frame edge in START) and half removal-style ones.
#
# Sizes: 59 tasks x 80 items (64 procedural renders x 2 filled slots, 16 scene3d frames x 1 slot) x 1
# augmentation: 7,189 triplets, every one from its own render and placement (variety beats repeats).
# Per task 4 items go to val and 4 to test: ~370 triplets each (the training loop validates on the first
# 256 of val, data.val_max_samples) and ~6,470 to train (about 3 epochs of the recipe's 2,400 steps x 8).
# Chosen on the photographic dev set (benchmarks/devset/): slots_per_source 2 +
# canvas.fill beat every slot of 20 renders with the crop scale [0.4, 0.95] by 10 / 5 IoU points
# (removal / video).
# 80 sources per task, not 40 (the first 40 are the 40-source build's own, byte for byte), with the same
# training steps: on two datagen seeds the tuning dev set +2.6 / +2.8 and +4.3 / +3.4 (removal / video),
# dev set 2 +2.6 / +2.5 and +5.0 / +3.8, the 96 tuning 3-D frames -1.6 and -0.5; the two builds 2.7 points
# apart on dev set 2's removal pairs instead of 5.1 (docs/results.md). Datagen takes twice as long (~2 min).
num_sources: 80
per_slot: 1
# At most 2 filled slots per render: a 12-slot egg carton does not make 12 near-identical
# triplets of small slots for every one of a coaster (median slot 0.75 -> 1.7 % of the frame).
slots_per_source: 2
source:
  size: 256               # the placed object is at most ~0.9 x 256 px wide: more resolution would be thrown away
  # 20 % of each task's items are 3-D placement scenes (the renderer of `slerp benchmark`: perspective
  # trays with cavities, the object elsewhere on the table at the start, light and camera changes),
  # framed as canvas.fill frames the renders and taken by the canvas as they are: 944 of 7,189 triplets.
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
