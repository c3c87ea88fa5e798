"""Learning an aligner from one uncalibrated camera: collection (:mod:`.collect`), datasets
(:mod:`.dataset`, :mod:`.dataset_files`), segmentation (:mod:`.segment`), augmentation
(:mod:`.augment`), the alignment models and the visual servo (:mod:`.align`), confidence
(:mod:`.confidence`), model files (:mod:`.modelio`, :mod:`.checkpoint`, :mod:`.bundle`) and the
pipeline that runs them in order (:mod:`.pipeline`).

Talks to the rig only through :mod:`skilladapt.protocols`.
"""
