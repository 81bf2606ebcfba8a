<!-- brdfkit: Sky: a sphere under a sky and sun (sunsky.xml's Hosek-Wilkie sky at its defaults, baked into an environment map; the sun upper left in front, black below the horizon): a structured environment whose reflection shows lobe shape and tails. -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="128"/>
    <default name="max_depth" value="3"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="30"/>
        <transform name="to_world">
            <lookat origin="0, 0, 4.5" target="0, 0, 0" up="0, 1, 0"/>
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

    <!-- The material under study; brdfkit replaces this element. -->
    <bsdf type="diffuse" id="material"/>

    <shape type="sphere">
        <ref id="material"/>
    </shape>

    <!-- sky.exr is sunsky.xml's emitter at its defaults (sun 35 degrees above the
         horizon from the upper left in front, turbidity 3, scales 2) on a 512 x 256
         latitude-longitude grid, 8 x 8 directions per pixel (pixels of 0.7 degrees,
         about the sun's 0.53): written by scripts/bake_sky.py, checked against a fresh
         bake by tests/test_scenes.py. An envmap renders it at about half the analytic
         emitter's cost, within ΔE2000 0.15 of it on eight of the catalog's presets
         (docs/rendering.md); sunsky.xml moves the sun. -->
    <emitter type="envmap">
        <string name="filename" value="sky.exr"/>
    </emitter>
</scene>
