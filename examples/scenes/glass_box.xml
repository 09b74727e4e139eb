<?xml version="1.0" encoding="utf-8"?>
<!-- glass_box: a rough glass box (GGX, IOR 1.5) holding thin fog and a small diffuse cube,
     on a diffuse floor, under an area light and a constant environment. z is up.
     The paper's inverse problem (a): recover the glass's roughness (glass.alpha) and the
     inner cube's position (object.translate) from two views (examples/inverse_glass_box.py).
     Parameters: res (film width and height), spp. -->
<scene version="3.0.0">
    <default name="res" value="64"/>
    <default name="spp" value="16"/>

    <integrator type="volpath" id="integrator">
        <integer name="max_depth" value="6"/>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="32"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="2.0, -3.4, 2.0" target="0, 0, 0.45" up="0, 0, 1"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <!-- a second view, from the -x side: seen from one view only, the inner cube's
         position along the line of sight is poorly determined behind the rough glass -->
    <sensor type="perspective" id="side">
        <float name="fov" value="32"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="-3.6, -1.0, 1.6" target="0, 0, 0.45" up="0, 0, 1"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <!-- floor: [-3, 3]^2 in the plane z = 0 -->
    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale x="3" y="3" z="1"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.5, 0.5, 0.5"/>
        </bsdf>
    </shape>

    <!-- the glass box: the cube [-1,1]^3 scaled to side 1, resting 0.02 above the floor;
         inside it, fog that scatters a little (sigma_t 0.6, albedo 0.9) -->
    <shape type="cube" id="box">
        <transform name="to_world">
            <scale value="0.5"/>
            <translate x="0" y="0" z="0.52"/>
        </transform>
        <bsdf type="roughdielectric" id="glass">
            <string name="distribution" value="ggx"/>
            <float name="alpha" value="0.2"/>
            <float name="int_ior" value="1.5"/>
            <float name="ext_ior" value="1.0"/>
        </bsdf>
        <medium type="homogeneous" name="interior" id="fog">
            <rgb name="sigma_t" value="0.6, 0.6, 0.6"/>
            <rgb name="albedo" value="0.9, 0.9, 0.9"/>
        </medium>
    </shape>

    <!-- the inner object: a diffuse cube of side 0.36 at the box's centre, in the fog -->
    <shape type="cube" id="object">
        <transform name="to_world">
            <scale value="0.18"/>
            <translate x="0" y="0" z="0.52"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.8, 0.25, 0.1"/>
        </bsdf>
    </shape>

    <!-- area light: a 3 x 3 square facing down from z = 2.6, large and dim, since light
         reaches the inside of the glass only through sampled refraction (no light sample
         crosses a dielectric) -->
    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale x="1.5" y="1.5" z="1"/>
            <rotate x="1" angle="180"/>
            <translate x="-0.4" y="0.3" z="2.6"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0, 0, 0"/>
        </bsdf>
        <emitter type="area">
            <rgb name="radiance" value="2, 2, 2"/>
        </emitter>
    </shape>

    <emitter type="constant" id="env">
        <rgb name="radiance" value="0.4, 0.4, 0.45"/>
    </emitter>
</scene>
