# Every key of `slerp place` / `slerp evaluate` (override with key=value on the command line).
seed: 0                      # RANSAC sampling
device: cpu                  # Slot-Net and learned backends: cpu | cuda | cuda:N

demo:                        # the human demonstration (masks on human_start / human_end)
  depth_change_m: 0.015      # end - start depth beyond this: the end object (nearer) / the start object (farther)
  colour_threshold: 30       # colour change (0-255, after a global per-channel gain) that grows an object mask
  stand_m: 0.003             # grown pixels must stand this far above the table
  shadow_spread: 2.0         # a darker pixel whose channel ratios stay within this factor is a cast shadow ...
  shadow_flat_m: 0.0025      # ... when its depth changed by less than this; shadows do not grow the object masks
  min_object_px: 30          # a depth-change blob smaller than this is not the object
  slot_from_depth: true      # the slot from the tray cavity (or seat) under the end object; false: Slot-Net's slot, unchecked
  slotnet_crop: auto         # auto: the crop the checkpoint was trained on (its config.json framing); change: Slot-Net
                             # predicts on the crop around the start/end change (slotnet/framing.py); arrival: on the
                             # crop around the changed region the object arrived in; none: on the whole frame (change
                             # let poor Slot-Net slots of a whole-frame model pass the check above on seat scenes:
                             # human slot IoU 87.7 -> 83.6, docs/results.md)
  slotnet_refine: guided     # guided: Slot-Net's mask snapped to the start frame's edges (slotnet/refine.py); none: as given
  slotnet_on_end: 0.5        # where depth finds no slot, Slot-Net's is used when this share of it lies under the end
                             # object and it covers this share of the end object (a lax 0.2 let the CPU recipe's
                             # slots, 5x the object, replace a seat found in depth: human slot 94 -> 18)
  cavity_gap_m: 0.003        # a cavity lies this far below the tray top
  max_slot_ratio: 4.0        # a cavity larger than the end object x this is not its slot

video:                       # the human RGB-D video (human.mp4 + human_depth/)
  depth_change_m: 0.015      # a pixel moved between frames: its depth changed by more than this
  gray_change: 40            # ... or its grey value by more than this (0-255)
  moving_share: 0.002        # a transition moves when more than this share of the pixels moved
  still_frames: 5            # the start / end depths are medians over up to this many still frames

track:                       # following the object through the human video (start frame -> end frame)
  backend: auto              # auto | classical | sam2
  model: null                # sam2: a local transformers Sam2 folder (Sam2VideoModel)
  frames: 8                  # sam2: at most this many frames, evenly spaced from the start to the end frame
  min_score: 0.5             # sam2: a tracked end mask with a lower object score is not used

reid:                        # object + demonstrated slot in the robot view
  backend: auto              # auto | geometric | classical | sam2
  model: null                # sam2: a local transformers Sam2 folder (Sam2VideoModel)
  object_height_m: 0.01      # geometric: regions standing this far above the table are objects (and the tray)
  min_region_px: 40          # geometric: smaller regions are ignored
  grow_height_m: 0.003       # geometric: the object mask grows into nearby pixels this far above the table
  colour_spread: 1           # geometric: hue / saturation histogram bins also count for neighbours this many bins away
  slotnet_on_end: 0.5        # where depth finds no slot, Slot-Net's is used when this share of it lies under the end
                             # object and it covers this share of the end object (a lax 0.2 let the CPU recipe's
                             # slots, 5x the object, replace a seat found in depth: human slot 94 -> 18)
  cavity_gap_m: 0.003        # geometric: a cavity lies this far below the tray top
  min_slot_px: 40            # geometric: smaller cavities are ignored
  slot_context: 2.5          # classical: keypoints within slot size x this of the slot locate it
  ransac_px: 3.0             # classical: homography RANSAC reprojection threshold (px)
  min_matches: 8             # classical: fewer homography inliers = not found
  ratio: 0.8                 # classical / geometric: SIFT ratio test
  max_features: 5000         # classical: strongest SIFT keypoints per full image

slots:                       # every similar empty slot in the robot view
  backend: auto              # auto | ncc | dinov2
  model: null                # dinov2: a local transformers Dinov2 folder
  enabled: true              # false: only the demonstrated slot
  max_slots: 16              # similar slots beyond the demonstrated one
  threshold: 0.6             # ncc: normalised cross-correlation of the slot template
  dinov2_threshold: 0.85     # dinov2: cosine similarity of window features to the slot's
  dinov2_side: 448           # dinov2: long side of the image the features are computed on
  nms: 0.6                   # peaks closer than template side x this are one slot
  max_object_overlap: 0.1    # a candidate covering more of the robot object mask than this share is dropped

matching:                    # 2-D keypoints on the three patch pairs
  backend: auto              # auto | sift | lightglue | efficientloftr
  lightglue_model: null      # lightglue: local LightGlueForKeypointMatching folder (it holds its SuperPoint)
  efficientloftr_model: null # efficientloftr: local EfficientLoFTR folder
  box_pad: 0.2               # patch = mask box grown by this share of its longer side on each side
  ratio: 0.8                 # sift: Lowe ratio test
  mutual: true               # sift: keep only mutual nearest neighbours
  max_features: 4000         # sift: per patch
  min_patch_side: 240        # sift: a patch whose longer side is shorter is upsampled to it first
  patch_side: 480            # learned matchers: each patch is letterboxed into a square of this side
  learned_threshold: 0.0     # learned matchers: minimum matching score

geometry:                    # 3-D lifting and transforms
  inlier_threshold_m: 0.004  # RANSAC inlier distance (metres)
  min_inliers: 6             # fewer: that transform (and every slot that needs it) is null
  iterations: 500
  mask_erode_px: 2           # object keypoints must lie this far inside the object mask (depth edges)

depth:                       # depth for frames without a depth file
  backend: auto              # auto | sensor | depth_anything
  model: null                # depth_anything: a local transformers depth-estimation folder
  scale_m: 1.0               # depth_anything: metres per unit of the (relative) prediction

output:
  overlay_alpha: 0.5
