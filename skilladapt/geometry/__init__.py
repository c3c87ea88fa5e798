"""Geometry: SE(3) (:mod:`.se3`, with SO(3) in :mod:`.so3` and plain-float single-pose fast paths), the
corrective transform and how it rewrites commands (:mod:`.correction`), the one registry of command
kinds (:mod:`.commands`: rewrite by ``C``, to and from absolute poses, the one correction resolver),
time scalings (:mod:`.timing`: the one minimum-jerk profile), error metrics (:mod:`.metrics`) and
declared object symmetries (:mod:`.symmetry`).

Pure numpy; imports nothing else of the package but :mod:`skilladapt.errors` and :mod:`skilladapt.types`.
"""
