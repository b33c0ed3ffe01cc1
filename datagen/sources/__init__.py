"""Sources of object-centric images (END images with filled slots)."""
from slotnet.registry import BackendRegistry

SOURCES = BackendRegistry(
    "source",
    {
        "procedural": "datagen.sources.procedural",  # the embedded renderer (oracle start images)
        "coco": "datagen.sources.coco",  # user photos annotated in COCO JSON (+ relations)
        "scene3d": "datagen.sources.scene3d",  # the 3-D ray caster: perspective start/end frame pairs (oracle start)
    },
)
