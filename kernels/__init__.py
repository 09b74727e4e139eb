"""Warp code only: @wp.func and @wp.kernel, one light-transport concern a file.

Kernels never import the scene model; they take flat Warp arrays and structs
(see `kernels.scene_data`).
"""
