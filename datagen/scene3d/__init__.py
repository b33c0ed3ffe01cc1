"""A 3-D tabletop renderer: analytic ray casting in numpy (exact depth and per-pixel ids, no new dependency).

    spec = sample_scene(seed, Variation(new_viewpoint=True, new_table=False, new_occupancy=False))
    video = HumanVideo(spec)            # the human demonstration, frame by frame (hand + arm carry the object)
    robot = robot_views(spec)           # the robot view, its empty slots, the object placed in each

Modules: ``camera`` (pinhole camera, orthographic light grid), ``primitives`` (table plane, boxes,
upright cylinders, capsules, perforated slabs = cavity walls), ``raycast`` (z-buffer, Lambert + ambient + highlights,
shadow maps, static/dynamic compositing), ``materials`` (procedural textures, lighting, white balance),
``sensor`` (depth noise growing with distance, mm steps, edge holes, dropouts; RGB noise), ``tray``
(cavity trays and flat seats with identical slots), ``objects`` (pick objects, distractors, hand model),
``layout`` (scene sampling: what stands where in each view, cameras, light), ``views`` (primitives and
exact masks of a view), ``video`` (the demonstration's timeline). ``datagen`` uses it as a Slot-Net
source; ``slerp benchmark`` writes its scene folders from it.
"""
