<?xml version="1.0" encoding="utf-8"?>
<!-- mirror_and_pane: two boxes on a floor under a constant sky. The left one stands before a
     flat mirror and is seen directly and in it (docs/mirrors.md); the right one is seen
     through a thick pane of glass (IOR 1.5, 0.3 thick, turned 25 degrees: docs/refraction.md).
     examples/mirror_and_pane.py renders the derivatives by each box's x. z is up.
     Parameters (load_file(path, res="32")): res; spp. -->
<scene version="3.0.0">
    <default name="res" value="128"/>
    <default name="spp" value="64"/>

    <integrator type="path" id="integrator">
        <integer name="max_depth" value="6"/>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, -3.4, 1.2" target="0, 1.0, 0.45" up="0, 0, 1"/>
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

    <!-- floor: [-3,3]^2 at z = 0 -->
    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale x="3" y="3" z="1"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.6, 0.6, 0.6"/>
        </bsdf>
    </shape>

    <!-- mirror: 1.6 x 1.6 in the plane y = 1 on the left, its lower edge 5 cm above the floor
         (a shape cutting through the floor would make a discontinuity no mesh edge carries) -->
    <shape type="rectangle" id="mirror">
        <transform name="to_world">
            <scale x="0.8" y="0.8" z="1"/>
            <rotate x="1" angle="90"/>
            <translate x="-0.9" y="1" z="0.85"/>
        </transform>
        <bsdf type="conductor"/>
    </shape>

    <!-- box: 0.4 x 0.4 x 0.5, resting on the floor before the mirror -->
    <shape type="cube" id="box">
        <transform name="to_world">
            <scale x="0.2" y="0.2" z="0.25"/>
            <translate x="-0.7" y="0.3" z="0.25"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.8, 0.35, 0.2"/>
        </bsdf>
    </shape>

    <!-- box2: the same size, on the right, behind the pane -->
    <shape type="cube" id="box2">
        <transform name="to_world">
            <scale x="0.2" y="0.2" z="0.25"/>
            <translate x="0.75" y="0.3" z="0.25"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.2, 0.45, 0.8"/>
        </bsdf>
    </shape>

    <!-- pane: a glass slab before box2, its lower face 5 cm above the floor -->
    <shape type="cube" id="pane">
        <transform name="to_world">
            <scale x="0.6" y="0.15" z="0.8"/>
            <rotate z="1" angle="25"/>
            <translate x="0.8" y="-1.0" z="0.85"/>
        </transform>
        <bsdf type="dielectric">
            <float name="int_ior" value="1.5"/>
        </bsdf>
    </shape>

    <emitter type="constant">
        <rgb name="radiance" value="1, 1, 1"/>
    </emitter>
</scene>
