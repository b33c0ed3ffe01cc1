"""Outpaint stage: fill the canvas background around the placed object-centric crop."""
from slotnet.registry import BackendRegistry

OUTPAINT = BackendRegistry(
    "outpaint",
    {
        "procedural": "datagen.outpaint.procedural",  # table textures, gradients, distractors
        "sdxl": "datagen.outpaint.sdxl",  # ControlNet (inpaint + ZoeDepth) + SDXL, SDXL refine
    },
)
