<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-12T10:04:00.279927+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="avsignal.nod.xml"/>
        <edge-files value="avsignal.edg.xml"/>
        <connection-files value="avsignal.con.xml"/>
        <tllogic-files value="avsignal.tll.xml"/>
    </input>

    <output>
        <output-file value="avsignal.net.xml"/>
    </output>

    <processing>
        <offset.disable-normalization value="true"/>
    </processing>

    <junctions>
        <no-turnarounds value="true"/>
    </junctions>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="-415.00,-415.00,415.00,415.00" origBoundary="-415.00,-415.00,415.00,415.00" projParameter="!"/>

    <edge id=":C_0" function="internal">
        <lane id=":C_0_0" index="0" speed="13.00" length="30.00" width="3.20" shape="-1.60,15.00 -1.60,-15.00"/>
    </edge>
    <edge id=":C_1" function="internal">
        <lane id=":C_1_0" index="0" speed="13.00" length="30.00" width="3.20" shape="15.00,1.60 -15.00,1.60"/>
    </edge>
    <edge id=":C_2" function="internal">
        <lane id=":C_2_0" index="0" speed="13.00" length="30.00" width="3.20" shape="1.60,-15.00 1.60,15.00"/>
    </edge>
    <edge id=":C_3" function="internal">
        <lane id=":C_3_0" index="0" speed="13.00" length="30.00" width="3.20" shape="-15.00,-1.60 15.00,-1.60"/>
    </edge>

    <edge id="in1" from="src1" to="C" priority="-1">
        <lane id="in1_0" index="0" speed="13.00" length="400.00" width="3.20" shape="-415.00,-1.60 -15.00,-1.60"/>
    </edge>
    <edge id="in2" from="src2" to="C" priority="-1">
        <lane id="in2_0" index="0" speed="13.00" length="400.00" width="3.20" shape="1.60,-415.00 1.60,-15.00"/>
    </edge>
    <edge id="in3" from="src3" to="C" priority="-1">
        <lane id="in3_0" index="0" speed="13.00" length="400.00" width="3.20" shape="415.00,1.60 15.00,1.60"/>
    </edge>
    <edge id="in4" from="src4" to="C" priority="-1">
        <lane id="in4_0" index="0" speed="13.00" length="400.00" width="3.20" shape="-1.60,415.00 -1.60,15.00"/>
    </edge>
    <edge id="out1" from="C" to="dst1" priority="-1">
        <lane id="out1_0" index="0" speed="13.00" length="400.00" width="3.20" shape="15.00,-1.60 415.00,-1.60"/>
    </edge>
    <edge id="out2" from="C" to="dst2" priority="-1">
        <lane id="out2_0" index="0" speed="13.00" length="400.00" width="3.20" shape="1.60,15.00 1.60,415.00"/>
    </edge>
    <edge id="out3" from="C" to="dst3" priority="-1">
        <lane id="out3_0" index="0" speed="13.00" length="400.00" width="3.20" shape="-15.00,1.60 -415.00,1.60"/>
    </edge>
    <edge id="out4" from="C" to="dst4" priority="-1">
        <lane id="out4_0" index="0" speed="13.00" length="400.00" width="3.20" shape="-1.60,-15.00 -1.60,-415.00"/>
    </edge>

    <tlLogic id="C" type="static" programID="0" offset="3">
        <phase duration="12" state="GrGr"/>
        <phase duration="3"  state="yryr"/>
        <phase duration="12" state="rGrG"/>
        <phase duration="3"  state="ryry"/>
    </tlLogic>

    <junction id="C" type="traffic_light" x="0.00" y="0.00" incLanes="in4_0 in3_0 in2_0 in1_0" intLanes=":C_0_0 :C_1_0 :C_2_0 :C_3_0" shape="-15.00,-15.00 15.00,-15.00 15.00,15.00 -15.00,15.00" customShape="1">
        <request index="0" response="0000" foes="1010" cont="0"/>
        <request index="1" response="0101" foes="0101" cont="0"/>
        <request index="2" response="0000" foes="1010" cont="0"/>
        <request index="3" response="0101" foes="0101" cont="0"/>
    </junction>
    <junction id="dst1" type="dead_end" x="415.00" y="0.00" incLanes="out1_0" intLanes="" shape="415.00,-3.20 415.00,0.00"/>
    <junction id="dst2" type="dead_end" x="0.00" y="415.00" incLanes="out2_0" intLanes="" shape="3.20,415.00 0.00,415.00"/>
    <junction id="dst3" type="dead_end" x="-415.00" y="0.00" incLanes="out3_0" intLanes="" shape="-415.00,3.20 -415.00,0.00"/>
    <junction id="dst4" type="dead_end" x="0.00" y="-415.00" incLanes="out4_0" intLanes="" shape="-3.20,-415.00 0.00,-415.00"/>
    <junction id="src1" type="dead_end" x="-415.00" y="0.00" incLanes="" intLanes="" shape="-415.00,0.00 -415.00,-3.20"/>
    <junction id="src2" type="dead_end" x="0.00" y="-415.00" incLanes="" intLanes="" shape="0.00,-415.00 3.20,-415.00"/>
    <junction id="src3" type="dead_end" x="415.00" y="0.00" incLanes="" intLanes="" shape="415.00,0.00 415.00,3.20"/>
    <junction id="src4" type="dead_end" x="0.00" y="415.00" incLanes="" intLanes="" shape="0.00,415.00 -3.20,415.00"/>

    <connection from="in1" to="out1" fromLane="0" toLane="0" via=":C_3_0" tl="C" linkIndex="0" dir="s" state="o"/>
    <connection from="in2" to="out2" fromLane="0" toLane="0" via=":C_2_0" tl="C" linkIndex="1" dir="s" state="O"/>
    <connection from="in3" to="out3" fromLane="0" toLane="0" via=":C_1_0" tl="C" linkIndex="2" dir="s" state="o"/>
    <connection from="in4" to="out4" fromLane="0" toLane="0" via=":C_0_0" tl="C" linkIndex="3" dir="s" state="O"/>

    <connection from=":C_0" to="out4" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_1" to="out3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_2" to="out2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_3" to="out1" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
