"""The procedural source backend: ids, determinism, errors, registry."""
from __future__ import annotations

import numpy as np
import pytest

from datagen.sources import SOURCES
from datagen.sources.procedural import ProceduralSource
from datagen.stage_types import ObjectCentricImage
from slotnet.errors import SampleError, UserError

CFG = {"num_sources": 3, "source": {"size": 80}}


def test_backend_protocol_and_ids() -> None:
    cls = SOURCES.backend_class("procedural")
    assert cls is ProceduralSource
    assert (cls.name, cls.priority, cls.auto) == ("procedural", 10, True)
    assert cls.available(CFG, {})[0] is True
    ids = ProceduralSource(CFG).source_ids("egg in egg carton")
    assert ids == ["egg_in_egg_carton_0000", "egg_in_egg_carton_0001", "egg_in_egg_carton_0002"]
    assert all("." not in i for i in ids)


def _arrays(image: ObjectCentricImage) -> list[np.ndarray]:
    out = [image.end_image, image.foreground_alpha]
    for slot in image.slots:
        out += [slot.slot_mask, slot.object_mask, slot.start_image, slot.start_alpha]
    return out


@pytest.mark.parametrize(
    "task", ["muffin in muffin tray", "mug on coaster", "pen in pen holder", "fruit in organizer", "book in book holder"]
)
def test_same_seed_same_arrays_other_seed_differs(task: str) -> None:
    source = ProceduralSource(CFG)
    sid = source.source_ids(task)[0]
    first, again = source.load(task, sid, seed=42), source.load(task, sid, seed=42)
    assert first.params == again.params
    a, b = _arrays(first), _arrays(again)
    assert len(a) == len(b) and all(x.dtype == y.dtype and np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    other = source.load(task, sid, seed=43)
    assert other.end_image.shape != first.end_image.shape or not np.array_equal(other.end_image, first.end_image)


def test_bad_source_id_and_unknown_task() -> None:
    source = ProceduralSource(CFG)
    with pytest.raises(SampleError, match="egg_in_egg_carton_NNNN"):
        source.load("egg in egg carton", "mug_on_coaster_0000", seed=0)
    with pytest.raises(UserError, match="close matches"):
        source.source_ids("egg in carton")


def test_defaults_when_config_lacks_keys() -> None:
    source = ProceduralSource({})
    assert (source.size, source.num_sources) == (384, 8)
