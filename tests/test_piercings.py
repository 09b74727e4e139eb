"""Shapes that cut through each other (warp_rte.piercings): the line where they meet is a
visibility discontinuity that no mesh edge carries, so the call names it. Contact (a box
resting on a floor, a wall standing on one) is not a cut and is not named."""
import warnings

import pytest

import warp_rte as wr
from warp_rte.piercings import piercing_pairs


def box_on_floor(z, wall=False):
    """A 0.5-high box whose centre is at height z over a 6 x 6 floor (resting: z = 0.25)."""
    spec = {"type": "scene", "integrator": {"type": "path", "max_depth": 2},
            "camera": {"type": "perspective", "fov": 40,
                       "to_world": {"lookat": {"origin": [0, -3, 2], "target": [0, 0, 0.3], "up": [0, 0, 1]}},
                       "film": {"type": "hdrfilm", "width": 8, "height": 8}},
            "floor": {"type": "rectangle", "to_world": {"scale": [3, 3, 1]}},
            "box": {"type": "cube", "to_world": [{"scale": [0.25, 0.25, 0.25]}, {"translate": [0, 0, z]}]},
            "sky": {"type": "constant", "radiance": 1.0}}
    if wall:   # stands on the floor along y = 1, the floor going on behind it
        spec["wall"] = {"type": "rectangle", "to_world": [{"scale": [3, 1, 1]}, {"rotate": {"axis": [1, 0, 0], "angle": 90}},
                                                          {"translate": [0, 1, 1]}]}
    return wr.load_dict(spec)


@pytest.mark.parametrize("z,cut", [(0.25, False), (0.26, False), (0.2, True), (0.0, True)])
def test_cuts_are_found_and_contact_is_not(z, cut):
    pairs = piercing_pairs(box_on_floor(z, wall=True))
    assert pairs == ([("floor", "box")] if cut else []), pairs


def test_a_cut_is_named_by_the_call_that_meets_it():
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        wr.derivative_image(box_on_floor(0.2), "box.translate", direction=(1.0, 0.0, 0.0), spp=1, sppe=1, sppse=1)
    msgs = [str(x.message) for x in w if issubclass(x.category, UserWarning)]
    assert len(msgs) == 1 and "'floor' and 'box' cut through each other" in msgs[0], msgs
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wr.derivative_image(box_on_floor(0.25), "box.translate", direction=(1.0, 0.0, 0.0), spp=1, sppe=1, sppse=1)
