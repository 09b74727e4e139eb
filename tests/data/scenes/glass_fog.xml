<?xml version="1.0" encoding="utf-8"?>
<!-- glass_fog: a rough-glass box (GGX, alpha 0.2, int_ior 1.5, ext_ior Mitsuba's default
     "air") filled with a homogeneous HG fog, on a diffuse floor, lit by an area light above
     and to one side and a weak constant environment. z is up. The medium is the box's
     interior; the BSDF is the box's surface. Used by tests/test_references.py against
     tests/data/glass_fog_mitsuba_64.npy (benchmarks/make_mitsuba_refs.py).
     Parameters: res (film width and height), spp. -->
<scene version="3.0.0">
    <default name="res" value="64"/>
    <default name="spp" value="64"/>

    <integrator type="volpath" id="integrator">
        <integer name="max_depth" value="12"/>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="35"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, -4.5, 2.5" target="0, 0, 0.45" up="0, 0, 1"/>
        </transform>
        <sampler type="independent" id="sampler">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm" id="film">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
            <rfilter type="box"/>
            <string name="pixel_format" value="rgb"/>
        </film>
    </sensor>

    <!-- floor: [-3,3]^2 in the plane z = 0, normal +z -->
    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale x="3" y="3" z="1"/>
        </transform>
        <bsdf type="diffuse" id="floor_bsdf">
            <rgb name="reflectance" value="0.6, 0.6, 0.6"/>
        </bsdf>
    </shape>

    <!-- glass box of side 0.9, resting 0.05 above the floor, turned 30 degrees about z -->
    <shape type="cube" id="box">
        <transform name="to_world">
            <scale value="0.45"/>
            <rotate z="1" angle="30"/>
            <translate x="0" y="0" z="0.5"/>
        </transform>
        <bsdf type="roughdielectric" id="glass">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.2"/>
            <float name="int_ior" value="1.5"/>
        </bsdf>
        <medium type="homogeneous" name="interior" id="fog">
            <float name="sigma_t" value="1.5"/>
            <float name="albedo" value="0.9"/>
            <phase type="hg">
                <float name="g" value="0.4"/>
            </phase>
        </medium>
    </shape>

    <!-- area light: a 1 x 1 square above and to the right, facing the box -->
    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale value="0.5"/>
            <lookat origin="1.5, -1.0, 3.0" target="0, 0, 0.5" up="0, 0, 1"/>
        </transform>
        <emitter type="area" id="light_emitter">
            <rgb name="radiance" value="30, 30, 30"/>
        </emitter>
    </shape>

    <!-- weak environment -->
    <emitter type="constant" id="env">
        <rgb name="radiance" value="0.05, 0.05, 0.05"/>
    </emitter>
</scene>
