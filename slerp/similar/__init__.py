"""Similar empty slots in the robot view, besides the demonstrated one."""
from slotnet.registry import BackendRegistry

SIMILAR = BackendRegistry(
    "slots",
    {
        "ncc": "slerp.similar.ncc",  # normalised cross-correlation of the slot template + NMS (no weights)
        "dinov2": "slerp.similar.dinov2",  # transformers Dinov2Model patch-feature similarity
    },
)
