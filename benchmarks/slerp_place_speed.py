"""Time per stage of `slerp place` (classical backends, tiny Slot-Net) on synthetic 640x480 scenes.

    python -m benchmarks.slerp_place_speed [--n 6] [--checkpoint C] [--given-masks] [--human-source video|stills]

Builds ``--n`` scenes per setting with ``slerp benchmark`` into a temporary folder (or uses
``--scenes``), loads the Placer once (a tiny random-weight Slot-Net is written when no checkpoint is
given), then runs read (with ``--human-source video``: decoding the video and its depth folder and
choosing the frames) + place + write on every scene. Prints, per stage, the median wall time and
the median process CPU time (the machine is shared: CPU time is the figure that does not depend on
the other jobs), and the total per scene. The target is <= 3 s per scene.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=4, help="scenes per setting")
    parser.add_argument("--scenes", default=None, help="use these scene folders instead of building new ones")
    parser.add_argument("--checkpoint", default=None, help="Slot-Net checkpoint (default: a tiny random one)")
    parser.add_argument("--given-masks", action="store_true", help="give the three human masks (no Slot-Net)")
    parser.add_argument("--human-source", choices=["video", "stills"], default="video", help="the human frames (default video)")
    args = parser.parse_args()

    import torch

    from slerp.benchmark import SETTINGS, build_benchmark
    from slerp.evaluate import find_scenes
    from slerp.output import write_placement
    from slerp.place import DEFAULTS, Placer
    from slerp.scene import load_scene
    from slotnet.config import load_config
    from slotnet.imageio import read_mask

    print(f"torch threads {torch.get_num_threads()}")
    tmp = Path(tempfile.mkdtemp(prefix="slerp_speed_"))
    if args.scenes:
        scenes = find_scenes(args.scenes)
    else:
        for setting in SETTINGS:
            build_benchmark(tmp / "scenes", setting, args.n, seed=123)
        scenes = find_scenes(tmp / "scenes")
    checkpoint = args.checkpoint
    if checkpoint is None and not args.given_masks:
        from slotnet.model import SlotNet, SlotNetConfig

        checkpoint = str(tmp / "tiny_slotnet")
        SlotNet(SlotNetConfig.from_preset("tiny")).save_pretrained(checkpoint)
    cfg = load_config(DEFAULTS)
    started = time.perf_counter()
    placer = Placer(cfg, None if args.given_masks else checkpoint)
    print(f"Placer setup (backends + Slot-Net load, once per process): {time.perf_counter() - started:.2f} s")
    stages: dict[str, list[float]] = {}
    cpu_total: list[float] = []
    wall_total: list[float] = []
    for index, folder in enumerate(scenes):
        wall0, cpu0 = time.perf_counter(), time.process_time()
        scene = load_scene(folder, human_source=args.human_source, video_cfg=cfg)
        given = {}
        if args.given_masks:
            shape = scene.shape("human_start")
            given = {"human_slot_mask": read_mask(folder / "gt/human_slot.png", shape),
                     "human_object_mask": read_mask(folder / "gt/human_object.png", shape),
                     "human_end_object_mask": read_mask(folder / "gt/human_end_object.png", shape)}
        read_s = time.perf_counter() - wall0
        placement = placer.place(scene, **given)
        wall1 = time.perf_counter()
        write_placement(placement, scene, tmp / "out" / folder.name)
        write_s = time.perf_counter() - wall1
        cpu = time.process_time() - cpu0
        wall = time.perf_counter() - wall0
        if index == 0:
            print(f"first scene (warm-up, not counted): {wall:.2f} s wall")
            continue
        for name, seconds in {"read": read_s, **placement.timings_s, "write": write_s}.items():
            stages.setdefault(name, []).append(seconds)
        cpu_total.append(cpu)
        wall_total.append(wall)
    print(f"{len(wall_total)} scenes at 640x480, {'given human masks' if args.given_masks else 'Slot-Net tiny'}, "
          f"human {args.human_source}")
    print(f"{'stage':18s} {'median wall s':>14s}")
    for name, values in stages.items():
        print(f"{name:18s} {statistics.median(values):14.3f}")
    print(f"{'total wall':18s} {statistics.median(wall_total):14.3f}  (max {max(wall_total):.3f})")
    print(f"{'total CPU':18s} {statistics.median(cpu_total):14.3f}  (process CPU time, all threads)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
