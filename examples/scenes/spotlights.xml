<?xml version="1.0" encoding="utf-8"?>
<!-- spotlights: two spot lights over a diffuse floor in front of a diffuse back wall (lighting
     design). z is up; the floor is z = 0, the back wall the plane y = 2.
     Both spots hang 2.6 above the floor and, in this file, point straight down (-z); their
     `rotate` (an axis-angle in world space about the light's position, zero here) tilts them:
     a rotation about +x swings the beam towards the back wall, one about +y towards -x. A
     rotation about z only spins a spot about its own, round, beam, so the problems keep that
     component at zero.
     Nothing occludes the lights, so their direction, colour and falloff move no visibility edge.
     Parameters (load_file(path, res="32"), or [defaults] in a problem file): res; spp. -->
<scene version="3.0.0">
    <default name="res" value="128"/>
    <default name="spp" value="8"/>

    <integrator type="volpath" id="integrator">
        <integer name="max_depth" value="3"/>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="50"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, -4.5, 2.8" target="0, 0.6, 0.6" up="0, 0, 1"/>
        </transform>
        <sampler type="independent" id="sampler">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm" id="film">
            <integer name="width" value="$res"/>
            <integer name="height" value="$res"/>
            <rfilter type="box"/>
        </film>
    </sensor>

    <!-- floor: [-1,1]^2 scaled to [-4,4]^2 at z = 0, normal +z -->
    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale x="4" y="4" z="1"/>
        </transform>
        <bsdf type="diffuse" id="floor_bsdf">
            <rgb name="reflectance" value="0.7, 0.7, 0.7"/>
        </bsdf>
    </shape>

    <!-- back wall: 8 x 4, stood up at y = 2 facing -y, from the floor to z = 4 -->
    <shape type="rectangle" id="wall">
        <transform name="to_world">
            <scale x="4" y="2" z="1"/>
            <rotate x="1" angle="90"/>
            <translate x="0" y="2" z="2"/>
        </transform>
        <bsdf type="diffuse" id="wall_bsdf">
            <rgb name="reflectance" value="0.7, 0.7, 0.7"/>
        </bsdf>
    </shape>

    <emitter type="spot" id="spot1">
        <transform name="to_world">
            <lookat origin="-1.2, 0, 2.6" target="-1.2, 0, 0" up="0, 1, 0"/>
        </transform>
        <rgb name="intensity" value="30, 18, 6"/>
        <float name="cutoff_angle" value="30"/>
        <float name="beam_width" value="14"/>
    </emitter>

    <emitter type="spot" id="spot2">
        <transform name="to_world">
            <lookat origin="1.2, 0.3, 2.6" target="1.2, 0.3, 0" up="0, 1, 0"/>
        </transform>
        <rgb name="intensity" value="6, 14, 30"/>
        <float name="cutoff_angle" value="35"/>
        <float name="beam_width" value="18"/>
    </emitter>
</scene>
