# The defaults of slotnet's typed config sections (slotnet/sections.py).

framing:                 # the crop around the start/end change (slotnet predict --crop change, slerp's Slot-Net call)
  threshold: 12.0        # a pixel changed: its largest channel difference (0-255, after a per-channel gain) exceeds this
  relative: 0.25         # ... and this share of the frame's largest difference
  blur: 0.003            # Gaussian sigma of the difference, share of the frame's long side (2 px at 640)
  keep: 0.1              # changed regions smaller than this share of the largest one are noise
  margin: 0.1            # the change box grows by this x its long side on every side: 0.1 beat 0.25 on the 3-D
                         # human frames for the recipe (29.0 vs 25.4 IoU, 48 tuning scenes; 27.8 vs 23.2 on 24 others)
  arrival_margin: 0.75   # crop arrival: the arrival region's box grows by this x its long side on every side (the
                         # tray around the slot in view): 0.5 / 0.75 / 1.0 read 49.0 / - / 48.5 and 52.2 / 54.9 / 53.3 on
                         # two 48-scene tuning sets of 3-D human frames (recipe checkpoint)
  min_side: 0.25         # the square crop's side is at least this share of the frame's short side
  vote: 1.5              # crop arrival, two changed regions: Slot-Net predicts on the crop around each, and the region
                         # with the larger share of the predicted probability in it, + vote x the histogram evidence,
                         # is the arrival (null: the histograms alone). Tuning dev set (seed 5678, 240 pairs) removal /
                         # video, then 96 tuning 3-D human frames, two checkpoints: null 70.2 / 63.7, 68.6 / 61.1; 61.2,
                         # 59.0 | 1.0: 77.4 / 68.7, 74.5 / 66.4; 59.8, 59.0 | 1.5: 77.0 / 67.7, 74.8 / 64.3; 61.2, 59.0 |
                         # 2.0: 75.7 / 67.7, 74.1 / 64.3. One more forward pass for such a pair

arrival:                 # select=arrival: the predicted slot off the object's start place (slotnet/arrival.py)
  both_share: 0.3        # only when the slot has this share of its pixels in each of the two changed regions
  grow: 0.01             # a region reaches this share of the frame's long side past its changed pixels (6 px at 640)

refine:                  # Slot-Net's mask snapped to START's edges (slotnet/refine.py), after framing, before paste-back
  mode: guided           # none: the mask as the model gives it | guided: a guided filter of its probability, START's colour the guide
  radius: 0.75           # window radius in the model's tokens (12 px at 192 px / patch 16): 0.5 / 0.75 / 1.0 / 1.5 read
                         # 54.0 / 54.9 / 55.2 / 53.4 on 96 tuning 3-D human frames (51.0 unrefined), 64.4 / 64.7 / 64.3 /
                         # 61.6 on photographic dev set 2 (61.3 unrefined), the CPU recipe's checkpoint
  max_share: 0.25        # ... but at most this x the square root of the predicted mask's area: a whole-frame model's small
                         # slots (tuning 3-D whole frames 10.1 -> 12.7, 11.2 unrefined; its dev set 2 50.0 / 43.2 -> 52.5 / 46.1),
                         # the arrival crop's unchanged (61.2; dev set 2 72.8 / 61.7 -> 73.1 / 61.9)
  eps: 0.001             # regulariser on the guide's colour variance (colours in [0, 1]): 1e-4 / 1e-3 read alike, 1e-2 less
