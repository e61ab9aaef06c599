<?xml version="1.0" encoding="utf-8"?>
<!-- A painted cylinder for textured estimation (SPEC §7): the cylinder of cylinder.xml (radius 0.8, height 1.8,
     an open tube with its axis vertical; Mitsuba's cylinder has u = azimuth / 2π and v along the axis), lit by one
     point light, 256×192 pixels like painted_sphere.xml. reflectfit puts the parameters' reflectance on the BSDF with
     id="object". Added for the "fresh" cases of benchmarks/bench_textures.py. -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="width" value="256"/>
    <default name="height" value="192"/>

    <integrator type="direct">
        <integer name="emitter_samples" value="1"/>
        <integer name="bsdf_samples" value="0"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="28"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, 0, 6.5" target="0, 0, 0" up="0, 1, 0"/>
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

    <shape type="cylinder">
        <point name="p0" x="0" y="-0.9" z="0"/>
        <point name="p1" x="0" y="0.9" z="0"/>
        <float name="radius" value="0.8"/>
        <ref id="object"/>
    </shape>

    <emitter type="point">
        <point name="position" x="-3" y="1.5" z="5"/>
        <spectrum name="intensity" value="100"/>
    </emitter>
</scene>
