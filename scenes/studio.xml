<!-- brdfkit: Studio: the lecture's full lighting equation, a constant ambient term (the lecture's ambient light, radiance 0.3) plus one key point light (upper left, in front). -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="128"/>
    <default name="max_depth" value="3"/>
    <default name="radiance" value="0.3"/>
    <default name="light_position" value="-2, 2, 3"/>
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

    <!-- The ambient term: light from every direction (set radiance=0 for the key light alone). -->
    <emitter type="constant">
        <rgb name="radiance" value="$radiance"/>
    </emitter>

    <!-- The key light, as in point.xml: intensity 17 pi, irradiance pi at the sphere centre
         (set intensity=0 for the ambient term alone). -->
    <emitter type="point">
        <point name="position" value="$light_position"/>
        <rgb name="intensity" value="$intensity"/>
    </emitter>
</scene>
