"""Alignment networks (f coarse, g fine), their training, and the visual-servoing aligner."""
