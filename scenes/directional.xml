<!-- brdfkit: A sphere under one directional light (the lecture's directional light: a light at infinity, from the upper left). -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="128"/>
    <default name="max_depth" value="3"/>
    <default name="light_direction" value="1, -1, -1"/>
    <default name="irradiance" value="3.14159265"/>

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

    <!-- Irradiance pi: a Lambertian of albedo R facing the light has radiance R. -->
    <emitter type="directional">
        <vector name="direction" value="$light_direction"/>
        <rgb name="irradiance" value="$irradiance"/>
    </emitter>
</scene>
