"""2-D keypoint matching on a pair of patches (boxes around masks)."""
from slotnet.registry import BackendRegistry

MATCHING = BackendRegistry(
    "matching",
    {
        "sift": "slerp.matching.sift",  # OpenCV SIFT, ratio test, mutual check (no weights)
        "lightglue": "slerp.matching.lightglue",  # transformers SuperPoint + LightGlue
        "efficientloftr": "slerp.matching.efficientloftr",  # transformers EfficientLoFTR
    },
)
