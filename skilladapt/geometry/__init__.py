"""Geometry: SE(3) (:mod:`.se3`), the corrective transform and how it rewrites commands
(:mod:`.correction`), error metrics (:mod:`.metrics`) and declared object symmetries (:mod:`.symmetry`).

Pure numpy; imports nothing else of the package but :mod:`skilladapt.errors`.
"""
