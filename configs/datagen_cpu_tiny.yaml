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
  size: 256               # the crop is placed at most 0.8 x 256 px wide: more resolution would be thrown away
splits:
  val: 0.05
  test: 0.05
canvas:
  size: 256               # the model input side (slotnet_cpu_tiny: 128 today, 256 being tried); the loader resizes
