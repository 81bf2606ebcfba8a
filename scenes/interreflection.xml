<!-- brdfkit: Interreflection: a sphere on a ground of the same material under one point light, paths of up to 16 bounces: where energy-gaining models show their error. -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="128"/>
    <default name="max_depth" value="16"/>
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

    <!-- The ground: the same material, so that every bounce between the two goes through
         the BSDF under study. A disk of radius 10, normal +y, touching the sphere at
         (0, -1, 0); a disk, not a rectangle, because an analytic shape keeps the render
         at about twice point.xml's cost (a mesh in the scene doubles that). -->
    <shape type="disk">
        <transform name="to_world">
            <scale value="10"/>
            <rotate x="1" angle="-90"/>
            <translate y="-1"/>
        </transform>
        <ref id="material"/>
    </shape>

    <!-- The key light of point.xml. -->
    <emitter type="point">
        <point name="position" value="$light_position"/>
        <rgb name="intensity" value="$intensity"/>
    </emitter>
</scene>
