"""A cross-domain dev set for Slot-Net: photographic triplets from an evaluation-only generator.

It shares no code and no assets with the training renderer (``datagen``): photographs read out of
pinned wheels (:mod:`benchmarks.devset.assets`), its own pinhole camera and layered renderer
(:mod:`benchmarks.devset.scene`), its own scene composition (:mod:`benchmarks.devset.compose`) and
camera effects (:mod:`benchmarks.devset.effects`). ``build.py`` writes a plain folder that
``slotnet evaluate --data DIR`` reads; ``report.py`` prints the per-style table.
"""
