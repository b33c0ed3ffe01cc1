"""Depth for frames whose depth file is missing."""
from slotnet.registry import BackendRegistry

DEPTH = BackendRegistry(
    "depth",
    {
        "sensor": "slerp.depth.sensor",  # the scene's depth files (no estimation)
        "depth_anything": "slerp.depth.depth_anything",  # transformers depth estimation (DepthAnything / ZoeDepth)
    },
)
