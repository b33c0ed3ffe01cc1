"""Removal stage: make the START crop by removing the pick object from one filled slot."""
from slotnet.registry import BackendRegistry

REMOVAL = BackendRegistry(
    "removal",
    {
        "oracle": "datagen.removal.oracle",  # the renderer's true start image (procedural sources)
        "opencv": "datagen.removal.opencv",  # cv2.inpaint of the dilated pick-object mask
        "sdxl": "datagen.removal.sdxl",  # diffusers SDXL inpainting, LaMa/opencv second round
        "lama": "datagen.removal.lama",  # big-lama TorchScript file
    },
)
