<?xml version="1.0" encoding="utf-8"?>
<!-- nlos_smoke: a smoke plume hidden from the camera, seen only through a diffuse wall.
     z is up; the wall is the plane y = 0, facing -y.
     A spot light at (0, -4.6, 1.5) shines along +y through the smoke onto the wall; the camera
     at (3.2, -3.2, 1.5) looks at the wall obliquely. The smoke's null box lies outside the
     camera's view (examples/inverse_nlos.py and tests/test_inverse_examples.py check it), so
     every camera ray ends on the wall: the smoke shows only as the shadow and the glow it casts
     there (light -> smoke -> wall -> camera).
     The density grid nlos_smoke.vol (24^3, zero on its border) is written by
     the function write_grid of examples/inverse_nlos.py: two blobs in an L, so that its orientation
     shows in the shadow. Its to_world maps the grid's [0,1]^3 to a cube of side 0.8 whose
     minimum corner (-0.424, -2.7, 1.116) is the pivot of `smoke.rotate`.
     Parameters (load_file(path, res="32"), or [defaults] in a problem file): res; spp. -->
<scene version="3.0.0">
    <default name="res" value="64"/>
    <default name="spp" value="16"/>

    <integrator type="volpath" id="integrator">
        <integer name="max_depth" value="3"/>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="32"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="3.2, -3.2, 1.5" target="0.3, 0, 1.5" up="0, 0, 1"/>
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

    <!-- the relay wall: [-1,1]^2 scaled to 6 x 4, stood up (normal -y), centred at z = 1.5 -->
    <shape type="rectangle" id="wall">
        <transform name="to_world">
            <scale x="3" y="2" z="1"/>
            <rotate x="1" angle="90"/>
            <translate x="0" y="0" z="1.5"/>
        </transform>
        <bsdf type="diffuse" id="wall_bsdf">
            <rgb name="reflectance" value="0.8, 0.8, 0.8"/>
        </bsdf>
    </shape>

    <!-- the smoke's container: an index-matched (null) box holding the grid in every pose
         the problems allow (rotations about y through the pivot up to +-0.5 rad) -->
    <shape type="cube" id="smoke_box">
        <transform name="to_world">
            <scale x="0.785" y="0.45" z="0.785"/>
            <translate x="-0.059" y="-2.3" z="1.481"/>
        </transform>
        <bsdf type="null"/>
        <medium type="heterogeneous" name="interior" id="smoke">
            <volume type="gridvolume" name="sigma_t">
                <string name="filename" value="nlos_smoke.vol"/>
                <transform name="to_world">
                    <scale value="0.8"/>
                    <translate x="-0.424" y="-2.7" z="1.116"/>
                </transform>
            </volume>
            <float name="scale" value="6"/>
            <rgb name="albedo" value="0.6, 0.6, 0.6"/>
            <phase type="isotropic"/>
        </medium>
    </shape>

    <emitter type="spot" id="spot">
        <transform name="to_world">
            <lookat origin="0, -4.6, 1.5" target="0, 0, 1.5" up="0, 0, 1"/>
        </transform>
        <rgb name="intensity" value="40, 40, 40"/>
        <float name="cutoff_angle" value="28"/>
        <float name="beam_width" value="22"/>
    </emitter>
</scene>
