"""Segmentation: masks of moving things over a static background, UNet EEF and object segmenters."""

from skilladapt.learning.segment.flow import (
    changed,
    clean_mask,
    dataset_masks,
    flow,
    flow_mask,
    iou,
    moving_mask,
    to_gray,
)

__all__ = ["changed", "clean_mask", "dataset_masks", "flow", "flow_mask", "iou", "moving_mask", "to_gray"]
