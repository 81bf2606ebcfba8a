<!-- brdfkit: A sphere lit only by a constant environment (the lecture's ambient light). -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="128"/>
    <default name="max_depth" value="3"/>
    <default name="radiance" value="0.5"/>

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

    <emitter type="constant">
        <rgb name="radiance" value="$radiance"/>
    </emitter>
</scene>
