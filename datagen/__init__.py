"""datagen: the synthetic (start, end, slot mask) triplet factory.

Data flows one way: source -> removal -> prompt -> canvas/outpaint -> shard.
"""
__version__ = "0.1.0"
