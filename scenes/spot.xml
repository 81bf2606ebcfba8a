<!-- brdfkit: A sphere under one spotlight (the lecture's spot light: position, direction, cut-off angle). -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="128"/>
    <default name="max_depth" value="3"/>
    <default name="light_position" value="-2, 2, 3"/>
    <default name="light_target" value="0, 0, 0"/>
    <default name="cutoff_angle" value="12"/>
    <default name="beam_width" value="9"/>
    <default name="intensity" value="53.4"/>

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

    <emitter type="spot">
        <transform name="to_world">
            <lookat origin="$light_position" target="$light_target" up="0, 1, 0"/>
        </transform>
        <float name="cutoff_angle" value="$cutoff_angle"/>
        <float name="beam_width" value="$beam_width"/>
        <rgb name="intensity" value="$intensity"/>
    </emitter>
</scene>
