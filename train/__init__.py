"""train: Slot-Net fine-tuning on webdataset shards with accelerate."""
__version__ = "0.1.0"
