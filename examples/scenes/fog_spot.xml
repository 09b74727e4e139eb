<?xml version="1.0" encoding="utf-8"?>
<!-- fog_spot: a coloured fog box on a diffuse floor, lit by a spot light from above and
     one side, with a weak constant environment. z is up.
     Parameters (override with `warp-rte render ... -D res=32 -D spp=4`, or
     load_file(path, res="32")): res, the film's width and height; spp. -->
<scene version="3.0.0">
    <default name="res" value="128"/>
    <default name="spp" value="64"/>

    <integrator type="volpath" id="integrator">
        <integer name="max_depth" value="8"/>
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

    <!-- floor: the rectangle [-1,1]^2 scaled to [-3,3]^2 in the plane z = 0, normal +z -->
    <shape type="rectangle" id="floor">
        <transform name="to_world">
            <scale x="3" y="3" z="1"/>
        </transform>
        <bsdf type="diffuse" id="floor_bsdf">
            <rgb name="reflectance" value="0.6, 0.6, 0.6"/>
        </bsdf>
    </shape>

    <!-- fog box: the cube [-1,1]^3 scaled to side 0.9 and raised to rest 0.05 above the floor;
         index-matched (null) boundary. Blue is attenuated most, so the fog looks warm in
         transmission and blue-ish where it scatters. -->
    <shape type="cube" id="box">
        <transform name="to_world">
            <scale value="0.45"/>
            <translate x="0" y="0" z="0.5"/>
        </transform>
        <bsdf type="null"/>
        <medium type="homogeneous" name="interior" id="fog">
            <!-- sigma_t = scale * (0.6, 0.8, 1.0) = (1.5, 2.0, 2.5) per unit length; Mitsuba
                 refuses an rgb value above 1, so the magnitude goes in `scale` -->
            <rgb name="sigma_t" value="0.6, 0.8, 1.0"/>
            <float name="scale" value="2.5"/>
            <rgb name="albedo" value="0.85, 0.85, 0.85"/>
            <phase type="hg">
                <float name="g" value="0.3"/>
            </phase>
        </medium>
    </shape>

    <!-- spot light: above and to the right of the box, aimed at its centre -->
    <emitter type="spot" id="spot">
        <transform name="to_world">
            <lookat origin="2.0, -1.0, 3.0" target="0, 0, 0.5" up="0, 0, 1"/>
        </transform>
        <rgb name="intensity" value="40, 40, 40"/>
        <float name="cutoff_angle" value="25"/>
        <float name="beam_width" value="18"/>
    </emitter>

    <!-- weak environment light, so the shadowed side is not black -->
    <emitter type="constant" id="env">
        <rgb name="radiance" value="0.05, 0.05, 0.05"/>
    </emitter>
</scene>
