"""Diagnostics: what a benchmark's figure is made of (a chunk's phases timed apart,
solver iterations under vmap, the update's order) and MJX's physics against
dm_control's."""
