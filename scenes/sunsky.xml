<!-- brdfkit: Sunsky: sky.xml's sky and sun as Mitsuba's analytic sunsky (Hosek-Wilkie), with its sun direction, turbidity and scales as parameters; about twice sky.xml's render time. -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="res" value="128"/>
    <default name="max_depth" value="3"/>
    <default name="sun_direction" value="-1, 1, 1"/>
    <default name="turbidity" value="3"/>
    <default name="sun_scale" value="2"/>
    <default name="sky_scale" value="2"/>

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

    <!-- sunsky's zenith is its local +z; to_world turns it to the scene's up, +y.
         sun_direction (world space, towards the sun) -1, 1, 1: 35 degrees above the
         horizon, from the upper left in front, so that the sun's mirror reflection lies on
         the visible hemisphere (upper left, about 27 degrees from the centre) with room
         around it for lobe tails. The sky is black below the horizon: the lower half of a
         mirror sphere reflects nothing, and how a lobe blurs that horizon shows its shape.
         Scales 2: sunsky radiance is physical; at 2 the catalog's Lambert (albedo 0.8)
         peaks at about its albedo (0.77), as under directional.xml's light.
         Turbidity in [1, 10]. -->
    <emitter type="sunsky">
        <vector name="sun_direction" value="$sun_direction"/>
        <float name="turbidity" value="$turbidity"/>
        <float name="sun_scale" value="$sun_scale"/>
        <float name="sky_scale" value="$sky_scale"/>
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
        </transform>
    </emitter>
</scene>
