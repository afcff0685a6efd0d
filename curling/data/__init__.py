"""Observations: point-image catalogues (:class:`Images`) and pixelated images (:class:`PixelImage`)."""

from .images import Family, Images

__all__ = ["Family", "Images"]
