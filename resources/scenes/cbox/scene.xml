<?xml version="1.0" encoding="utf-8"?>
<!-- A small closed box room with one object per material family, for the `mitsuba` capture kind.
     Units: metres, +Y up. The sensor is supplied by the pipeline's camera rig. -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="6"/>
    </integrator>

    <bsdf type="diffuse" id="walls">
        <texture type="checkerboard" name="reflectance">
            <rgb name="color0" value="0.2, 0.25, 0.3"/>
            <rgb name="color1" value="0.7, 0.65, 0.55"/>
            <transform name="to_uv"><scale x="12" y="12"/></transform>
        </texture>
    </bsdf>

    <!-- Room: a cube seen from inside (normals flipped), 4 x 2.5 x 4 m, floor at y = 0. -->
    <shape type="cube" id="room">
        <transform name="to_world"><scale x="2" y="1.25" z="2"/><translate y="1.25"/></transform>
        <boolean name="flip_normals" value="true"/>
        <ref id="walls"/>
    </shape>

    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale x="0.5" y="0.4"/><rotate x="1" angle="90"/><translate y="2.49"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="12, 11.5, 11"/></emitter>
    </shape>

    <shape type="sphere" id="plastic_ball">
        <point name="center" x="-0.6" y="0.35" z="0"/>
        <float name="radius" value="0.35"/>
        <bsdf type="roughplastic">
            <rgb name="diffuse_reflectance" value="0.6, 0.2, 0.1"/>
            <float name="alpha" value="0.09"/>
            <float name="int_ior" value="1.5"/>
        </bsdf>
    </shape>

    <shape type="sphere" id="gold_ball">
        <point name="center" x="0.6" y="0.3" z="0.2"/>
        <float name="radius" value="0.3"/>
        <bsdf type="roughconductor">
            <string name="material" value="Au"/>
            <float name="alpha" value="0.16"/>
        </bsdf>
    </shape>

    <shape type="sphere" id="glass_ball">
        <point name="center" x="0.0" y="0.25" z="-0.7"/>
        <float name="radius" value="0.25"/>
        <bsdf type="dielectric"/>
    </shape>
</scene>
