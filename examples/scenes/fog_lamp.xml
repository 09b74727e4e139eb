<?xml version="1.0" encoding="utf-8"?>
<!-- fog_lamp: a spot light and a point light inside a thin fog that fills a room-sized box,
     over a diffuse floor. The beams are bright only near the lights, which free-flight
     sampling rarely visits in a thin medium: the case equiangular sampling is for
     (docs/equiangular.md; integrator property `equiangular`, warp-rte's own). z is up.
     Parameters (override with `warp-rte render ... -D res=32 -D spp=4`): res, spp. -->
<scene version="3.0.0">
    <default name="res" value="128"/>
    <default name="spp" value="64"/>

    <integrator type="volpath" id="integrator">
        <integer name="max_depth" value="8"/>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="50"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, -5.5, 1.2" target="0, 0, 0.9" up="0, 0, 1"/>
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

    <!-- floor: z = 0, [-2.5, 2.5]^2 -->
    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale x="2.5" y="2.5" z="1"/>
        </transform>
        <bsdf type="diffuse" id="floor_bsdf">
            <rgb name="reflectance" value="0.5, 0.5, 0.5"/>
        </bsdf>
    </shape>

    <!-- the fog: the cube [-1,1]^3 scaled to [-2.4, 2.4]^2 x [0.01, 2.41], index-matched -->
    <shape type="cube" id="room">
        <transform name="to_world">
            <scale x="2.4" y="2.4" z="1.2"/>
            <translate x="0" y="0" z="1.21"/>
        </transform>
        <bsdf type="null"/>
        <medium type="homogeneous" name="interior" id="fog">
            <rgb name="sigma_t" value="0.08, 0.1, 0.12"/>
            <float name="scale" value="1"/>
            <rgb name="albedo" value="0.9, 0.9, 0.9"/>
            <phase type="hg">
                <float name="g" value="0.2"/>
            </phase>
        </medium>
    </shape>

    <!-- a spot light hanging at the left, aimed down at the floor -->
    <emitter type="spot" id="spot">
        <transform name="to_world">
            <lookat origin="-0.9, 0.3, 2.0" target="-0.7, 0.2, 0" up="0, 1, 0"/>
        </transform>
        <rgb name="intensity" value="30, 25, 20"/>
        <float name="cutoff_angle" value="22"/>
        <float name="beam_width" value="15"/>
    </emitter>

    <!-- a small bulb at the right -->
    <emitter type="point" id="bulb">
        <point name="position" x="1.0" y="-0.4" z="1.0"/>
        <rgb name="intensity" value="4, 5, 6"/>
    </emitter>
</scene>
