# datagen settings of the CPU recipe, to go with configs/slotnet_cpu_tiny.yaml:
#   datagen build --task all --config configs/datagen_cpu_tiny.yaml --out D workers=2
#   train slotnet --config configs/slotnet_cpu_tiny.yaml data.train=D data.val=D output_dir=R
# Every other key keeps its datagen/defaults.yaml value: the domain randomization (textures,
# perspective up to 35 deg, clutter, cast shadows, glare, blur, per-frame camera effects),
# half video-style / half removal-style pairs, placement objects filling 15-80 % of the frame.
#
# Sizes: 59 tasks x 20 renders x ~3 filled slots x 1 augmentation: about 3,500 triplets, every one
# from its own render (variety beats repeats). Per task 1 render goes to val and 1 to test, so
# val and test hold ~180 triplets each (< 256: the training loop validates on all of val, so its
# IoU is the one `slotnet evaluate --split val` gives) and train ~3,200 (about 8 epochs of the
# 3,600 x 8 samples of slotnet_cpu_tiny).
num_sources: 20
per_slot: 1
source:
  size: 256               # the crop is placed at most 0.95 x 256 px wide: more resolution would be thrown away
splits:
  val: 0.05
  test: 0.05
canvas:
  size: 256               # the loader letterboxes to the model's input side
  # Placement objects fill 16-90 % of the frame's area (long side 0.4-0.95 of it). The default
  # [0.15, 0.8] (long side) makes the median slot 0.5 % of the frame: at the tiny model's input
  # (32 x 32 or 64 x 64 logits) such slots are 1-2 cells, and training sat at "predict nothing" for
  # 1000+ steps (measured). Here the median slot is 1.0 % of the frame (the dev set's is 4.5 %).
  scale: [0.4, 0.95]
