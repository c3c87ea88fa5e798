"""Skills and their adaptation: recorded skills (:mod:`.skills`), the aligner protocol
(:mod:`.aligner`), the :class:`~skilladapt.adaptation.adapter.GraspAdapter` that owns one aligner per
object and computes C, its saved state (:mod:`.state`) and the correction another process reads from
it (:mod:`.saved_correction`), the closed-loop policy wrapper (:mod:`.policy`) and the camera check
(:mod:`.camera_check`).
"""
