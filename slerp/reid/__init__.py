"""Re-identification of the pick object and the demonstrated slot in the robot view."""
from slotnet.registry import BackendRegistry

REID = BackendRegistry(
    "reid",
    {
        "geometric": "slerp.reid.geometric",  # table plane, objects and tray cavities from depth (no weights)
        "classical": "slerp.reid.classical",  # SIFT + homography, masks warped from the human frame (no weights)
        "sam2": "slerp.reid.sam2",  # transformers Sam2VideoModel on the two-frame video {human_start, robot}
    },
)
