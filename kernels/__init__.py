"""Device side of warp_erosion: Warp ``@wp.func`` and ``@wp.kernel`` definitions only.

One file per stage of the pipeline; no host state lives here. Host code in
:mod:`warp_erosion` launches these kernels.
"""
