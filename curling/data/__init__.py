"""Observations: point-image catalogues (:class:`Images`) and pixelated images (:class:`PixelImage`)."""
