# datagen from the 3-D tabletop renderer (datagen/sources/scene3d.py):
#   datagen build --task all --config configs/datagen_scene3d.yaml --out D
# Each source is one square camera frame pair (START: the slot empty and the object on the table,
# END: the object in the slot; camera nudged and light changed between them). The canvas takes the
# frame as it is: same size, scale 1, no rotation or margin (a 2-D placement on an outpainted table
# would turn the frame into a picture on another table), and no video-style pasting (START already
# shows the pick object). Its per-frame camera effects (jitter, blur, light gradient) stay on.
source:
  backend: scene3d
  size: 384
  # The camera zooms so the tray and the object's start place cover 30-90 % of the frame, as
  # canvas.fill frames the 2-D sources (median slot 0.37 % of the whole frame, 1.2 % at [0.15, 0.8]).
  # Mixed into the CPU recipe at 38 % of the samples it did not raise Slot-Net's IoU on the 3-D
  # benchmark's human frames and cost the dev set 5 points (docs/results.md).
  scene3d_fill: [0.3, 0.9]
num_sources: 40
per_slot: 1
canvas:
  size: 384
  scale: [1.0, 1.0]
  fill: null
  rotation_deg: 0.0
  margin: 0.0
  video_fraction: 0.0
  clutter_copies: [0, 0]
  clutter_placements: [0, 0]
