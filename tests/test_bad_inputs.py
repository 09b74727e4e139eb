"""Counts the kernels hold in 32-bit integers are refused past 2^31 - 1, never wrapped; values
past float32, NaN directions and a bare parameter name are refused too.

Before, spp = 2^32 + 1 rendered the spp = 1 image in 7 ms, spp = 2^32 gave NaN, and
max_depth = 2^32 rendered black (issue: reliability)."""
import re

import numpy as np
import pytest

import warp_rte as wr
from warp_rte.loader import SceneError

from conftest import REFS


@pytest.mark.parametrize("spp", [2**32 + 1, 2**32, 2**31, 0, -1, True, 2.0])
def test_bad_spp_is_refused_by_every_entry_point(spp):
    scene = wr.load_file(str(REFS / "S1.xml"))
    adj = np.ones((64, 64, 3), np.float32)
    for call in (lambda: wr.render(scene, spp=spp),
                 lambda: wr.gradient(scene, adj, ["fog.sigma_t"], spp=spp, boundary=False),
                 lambda: wr.derivative_image(scene, "fog.sigma_t", direction=(1, 0, 0), spp=spp,
                                             boundary=False)):
        with pytest.raises(ValueError, match=r"spp must be an integer in \[1, 2\^31 - 1\]"):
            call()


def test_integrator_depths_past_32_bits_are_refused():
    scene = wr.load_file(str(REFS / "S1.xml"))
    scene.integrator.max_depth = 2**32
    with pytest.raises(ValueError, match=r"integrator.max_depth must be an integer in \[-1, 2\^31 - 1\]"):
        wr.render(scene, spp=1)


@pytest.mark.parametrize("name,value", [("max_depth", "4294967296"), ("rr_depth", "4294967296")])
def test_xml_depths_past_32_bits_name_the_file_and_line(tmp_path, name, value):
    xml = (REFS / "S1.xml").read_text()
    if f'name="{name}"' not in xml:
        xml = xml.replace('<integer name="max_depth"', f'<integer name="{name}" value="{value}"/>\n'
                          '        <integer name="max_depth"', 1)
    else:
        xml = re.sub(rf'name="{name}" value="[^"]*"', f'name="{name}" value="{value}"', xml)
    path = tmp_path / "bad.xml"
    path.write_text(xml)
    with pytest.raises(SceneError, match=rf"bad.xml:\d+: integrator.{name}: .* outside the allowed range"):
        wr.load_file(str(path))


def test_xml_sample_count_past_32_bits_is_refused():
    with pytest.raises(SceneError, match=r"sample_count: .* outside the allowed range \[1, 2147483647\]"):
        wr.load_file(str(REFS / "S1.xml"), spp="99999999999999999999")


def test_values_past_float32_are_refused():
    """The kernels compute in float32: σt = 1e39 is finite in float64 but inf there."""
    scene = wr.load_file(str(REFS / "S1.xml"))
    with pytest.raises(wr.ParameterError, match=r"fog.sigma_t: .* does not fit in float32"):
        scene.params["fog.sigma_t"] = 1e39


def test_nan_direction_and_a_bare_parameter_name_are_refused():
    scene = wr.load_file(str(REFS / "S1.xml"))
    with pytest.raises(ValueError, match=r"direction \[nan, 0.0, 0.0\] for fog.sigma_t contains NaN"):
        wr.derivative_image(scene, "fog.sigma_t", direction=(np.nan, 0, 0), spp=1, boundary=False)
    with pytest.raises(TypeError, match=r"params must be a list of parameter names, got the string 'fog.sigma_t'"):
        wr.gradient(scene, np.ones((64, 64, 3), np.float32), "fog.sigma_t", spp=1, boundary=False)
