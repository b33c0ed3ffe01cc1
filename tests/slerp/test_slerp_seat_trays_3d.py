"""Seat trays and symmetric trays on `slerp benchmark` 3-D scenes (tuning seeds): with the human masks given,
the placement lands in the demonstrated slot where a striped tray's colours, seats on the table (beside a box that
passes for a tray), or a tray's half turn used to send it elsewhere."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from slerp.benchmark import build_scene
from slerp.cli import main
from slotnet.seeding import derive_seed

SCENES = {  # name: (setting, base seed, index) of `slerp benchmark --setting S --seed B`'s scene S_<index>
    "round_seats_on_a_striped_tray": ("occupancy", 18000, 0),  # 6 round seats on a tray printed in three stripes
    # 2 x 5 seats lying on the table, two of them occupied, turned by 179 degrees (92 before the table texture stopped
    # repeating, 2026-12-25, which changed every draw after the table's): only the two boxes standing on their seats,
    # lined up by the right turn, tell it from the mirror turn that the table's turn prior favours
    "ten_seats_on_the_table": ("view", 18000, 4),
    # 3 x 4 round cavities on a plain tray with no detail (a half-turn symmetry), turned by 93 degrees: past half its
    # symmetry angle, so the nearest turn is the mirror one (the scene "turned by its symmetry" before the table texture change
    # turned by only 24 degrees after it)
    "plain_tray_turned_by_its_symmetry": ("view", 14000, 8),
    # 2 x 5 seats lying on the table, three more occupied in the robot view, beside a grey box 9 x 8 x 4 cm that passes
    # for a tray in both views: registering the box sent the slot nowhere (IoU 0); the slot does not lie on it
    "seats_on_the_table_beside_a_wide_box": ("occupancy", 22500, 7),
    # 2 x 3 round seats on a plate 5 mm thick, four of them occupied in the robot view, where two boxes side by side
    # (12 cm high, 0.039 m² of footprint) passed for the tray instead of the plate (0.053 m²): no tray frame, IoU 0
    "seats_on_a_plate_beside_two_boxes": ("occupancy", 22500, 1),
}


@pytest.fixture(scope="module")
def placed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    root = tmp_path_factory.mktemp("seat_trays_3d")
    scenes = root / "scenes"
    for name, (setting, base, index) in SCENES.items():
        build_scene(scenes / name, setting, derive_seed(base, "slerp-benchmark", setting, index))
    metrics = root / "given.json"
    assert main(["evaluate", "--scenes", str(scenes), "--json", str(metrics), "--human-masks", "given",
                 "--human-source", "stills", "--quiet"]) == 0
    return {Path(s["scene"]).name: s for s in json.loads(metrics.read_text())["scenes"]}


@pytest.mark.parametrize("name", list(SCENES))
def test_the_placement_lands_in_the_demonstrated_slot(placed: dict[str, dict], name: str) -> None:
    metrics = placed[name]["metrics"]
    # 92-94 on two of them; 76 on the ten seats since the table texture change (the seat's mask, not its place: the
    # placement there is 1.4 mm off, and the previous code reads the same)
    assert metrics["slot_iou"] >= 75 and not metrics["mirror_slot"]
    assert metrics["chamfer_m"] <= 0.025  # the object's own fit adds up to ~16 mm on the round seats' tray

