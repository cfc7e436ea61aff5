"""Scenes shipped with warp_erosion (installed as ``warp_erosion.scenes``): TOML files a user can
run as they are, e.g. ``python -m warp_erosion.run dam_break``."""
