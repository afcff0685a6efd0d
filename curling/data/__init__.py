"""Observations: point-image catalogues (:class:`Images`) and pixelated images (:class:`PixelImage`)."""

from .images import Family, Images
from .pixels import PixelImage, pixel_centers, pixel_grid

__all__ = ["Family", "Images", "PixelImage", "pixel_grid", "pixel_centers"]
