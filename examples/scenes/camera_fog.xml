<?xml version="1.0" encoding="utf-8"?>
<!-- camera_fog: a fog box (index-matched boundary) holding a diffuse pillar, beside a
     diffuse block, on a floor in front of a back wall, under a square area light. z is up.
     The paper's inverse problem (b): recover the camera's pose (camera.translate and
     camera.rotate) from one image (examples/inverse_camera.py). Every edge in view moves
     with the camera, inside the fog and outside it.
     Parameters: res (film width and height), spp. -->
<scene version="3.0.0">
    <default name="res" value="64"/>
    <default name="spp" value="16"/>

    <integrator type="volpath" id="integrator">
        <integer name="max_depth" value="6"/>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="40"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="2.2, -3.6, 2.1" target="0, 0, 0.6" up="0, 0, 1"/>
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
            <rgb name="reflectance" value="0.55, 0.55, 0.5"/>
        </bsdf>
    </shape>

    <!-- back wall: [-3, 3] x [0, 3] in the plane y = 1.6, facing -y -->
    <shape type="rectangle" id="wall">
        <transform name="to_world">
            <scale x="3" y="1.5" z="1"/>
            <rotate x="1" angle="90"/>
            <translate x="0" y="1.6" z="1.5"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.3, 0.45, 0.6"/>
        </bsdf>
    </shape>

    <!-- fog box: 1.6 x 1.6 x 1.2, 0.02 above the floor (a medium's face that coincides
         with a surface makes the medium's border ambiguous), sigma_t 0.6, albedo 0.85 -->
    <shape type="cube" id="fogbox">
        <transform name="to_world">
            <scale x="0.8" y="0.8" z="0.6"/>
            <translate x="-0.3" y="0" z="0.62"/>
        </transform>
        <bsdf type="null"/>
        <medium type="homogeneous" name="interior" id="fog">
            <rgb name="sigma_t" value="0.6, 0.6, 0.6"/>
            <rgb name="albedo" value="0.85, 0.85, 0.85"/>
        </medium>
    </shape>

    <!-- a pillar inside the fog: 0.3 x 0.3 x 0.9 -->
    <shape type="cube" id="pillar">
        <transform name="to_world">
            <scale x="0.15" y="0.15" z="0.45"/>
            <translate x="-0.4" y="0.1" z="0.45"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.7, 0.7, 0.7"/>
        </bsdf>
    </shape>

    <!-- a block outside the fog: 0.5 x 0.5 x 0.5, turned 30 degrees -->
    <shape type="cube" id="block">
        <transform name="to_world">
            <scale value="0.25"/>
            <rotate z="1" angle="30"/>
            <translate x="1.0" y="0.5" z="0.25"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.8, 0.3, 0.15"/>
        </bsdf>
    </shape>

    <!-- area light: a 1 x 1 square facing down from z = 2.8 -->
    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale x="0.5" y="0.5" z="1"/>
            <rotate x="1" angle="180"/>
            <translate x="0.3" y="-0.4" z="2.8"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0, 0, 0"/>
        </bsdf>
        <emitter type="area">
            <rgb name="radiance" value="12, 12, 12"/>
        </emitter>
    </shape>
</scene>
