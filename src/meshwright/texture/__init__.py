"""texture: colour for meshes from photos (seeds 002 and 000).

Surface samples (:mod:`.samples`), visibility per sample and photo by z-buffer or ray casting
(:mod:`.visibility`), colour sampling (:mod:`.colours`), blending weights and eq. 2.17 blending
(:mod:`.blend`), radiometric correction between photos (:mod:`.radiometric`), filling of unseen
parts (:mod:`.fill`), UV atlases and texture baking (:mod:`.atlas`).
"""
