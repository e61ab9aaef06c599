<?xml version="1.0" encoding="utf-8"?>
<!-- A painted flat tile for textured estimation (SPEC §7): Mitsuba's rectangle (u along its local x, v along its
     local y, each 0..1 over the tile) scaled to 2.6 × 2, turned 20° in its plane and tilted 10° towards the camera,
     which looks at it from slightly below; the point light near the camera puts a broad highlight on the upper right
     of the tile. 256×192 pixels. reflectfit puts the parameters' reflectance on the BSDF with id="object". -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="width" value="256"/>
    <default name="height" value="192"/>
    <integrator type="direct">
        <integer name="emitter_samples" value="1"/>
        <integer name="bsdf_samples" value="0"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="30"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, -1.5, 5.5" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <bsdf type="torrance_sparrow" id="object">
        <float name="alpha" value="0.3"/>
        <float name="beta" value="0.5"/>
        <float name="gamma" value="0.15"/>
        <float name="n" value="1.5"/>
        <spectrum name="reflectance" value="0.5"/>
    </bsdf>
    <shape type="rectangle">
        <transform name="to_world">
            <scale x="1.3" y="1.0"/>
            <rotate z="1" angle="20"/>
            <rotate x="1" angle="10"/>
        </transform>
        <ref id="object"/>
    </shape>
    <emitter type="point">
        <point name="position" x="1.2" y="0.3" z="5"/>
        <spectrum name="intensity" value="60"/>
    </emitter>
</scene>
