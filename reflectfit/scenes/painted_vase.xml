<?xml version="1.0" encoding="utf-8"?>
<!-- The vase of vase.xml with texture coordinates (scenes/meshes/vase_uv.ply, made by tools/make_vase_mesh.py: u = azimuth / 2π, v along the height, polar maps on the caps), for a painted concave object (SPEC §7); the path integrator (3 bounces) includes its interreflections. reflectfit puts the parameters' reflectance (a spectral_bitmap texture for a textured estimate) on the BSDF with id="object". -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="width" value="160"/>
    <default name="height" value="120"/>

    <integrator type="path">
        <integer name="max_depth" value="3"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="28"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, 0.5, 6" target="0, 0, 0" up="0, 1, 0"/>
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

    <shape type="ply">
        <string name="filename" value="meshes/vase_uv.ply"/>
        <ref id="object"/>
    </shape>

    <emitter type="point">
        <point name="position" x="2.5" y="3" z="5"/>
        <spectrum name="intensity" value="100"/>
    </emitter>
</scene>
