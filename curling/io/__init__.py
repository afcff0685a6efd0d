"""Input and output: FITS maps with a celestial WCS (:mod:`curling.io.fits`).

::

    from curling.io import write_fits_map, read_fits_map, read_fits_maps
"""
from .fits import (FitsMap, atomic_write, lenstool_to_sky, read_fits_map, read_fits_maps,
                   sky_to_lenstool, wcs_for_grid, write_fits_map)

__all__ = ["write_fits_map", "read_fits_map", "read_fits_maps", "FitsMap", "wcs_for_grid",
           "lenstool_to_sky", "sky_to_lenstool", "atomic_write"]
