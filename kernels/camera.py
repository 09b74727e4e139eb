"""The perspective camera, exactly as Mitsuba's `perspective` sensor with a box filter.

For film position (x, y) in [0, W) x [0, H):
    d = normalize(f + (2x/W - 1) · k_x r + (1 - 2y/H) · k_y u)
with f, r, u the camera's forward, right and up axes and k_x, k_y the tangents of the
half field of view (tests/data/refs/README.md). The frame is an array so that the camera's
pose and fov are differentiable.
"""
import warp as wp


@wp.struct
class Camera:
    frame: wp.array(dtype=wp.vec3)   # (4,): origin, k_x·right, k_y·up, forward
    width: int
    height: int
    medium: int                      # medium the camera sits in, -1: vacuum
    near_clip: float


@wp.func
def camera_ray(cam: Camera, x: float, y: float):
    """Primary ray through film position (x, y): (origin, unit direction), differentiable."""
    origin = cam.frame[0]
    right = cam.frame[1]
    up = cam.frame[2]
    forward = cam.frame[3]
    sx = 2.0 * x / float(cam.width) - 1.0
    sy = 1.0 - 2.0 * y / float(cam.height)
    d = wp.normalize(forward + sx * right + sy * up)
    # rays start on the near plane, as in Mitsuba
    o = origin + d * (cam.near_clip / wp.dot(d, forward))
    return o, d
