<?xml version="1.0" encoding="UTF-8"?>
<!-- written by avsignal.world.network.write_sources from Geometry(control_zone=400.0, box=30.0, exit_zone=400.0, v_max=13.0); do not edit -->
<edges version="1.20" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="in1" from="src1" to="C" numLanes="1" speed="13" width="3.2"/>
    <edge id="out1" from="C" to="dst1" numLanes="1" speed="13" width="3.2"/>
    <edge id="in2" from="src2" to="C" numLanes="1" speed="13" width="3.2"/>
    <edge id="out2" from="C" to="dst2" numLanes="1" speed="13" width="3.2"/>
    <edge id="in3" from="src3" to="C" numLanes="1" speed="13" width="3.2"/>
    <edge id="out3" from="C" to="dst3" numLanes="1" speed="13" width="3.2"/>
    <edge id="in4" from="src4" to="C" numLanes="1" speed="13" width="3.2"/>
    <edge id="out4" from="C" to="dst4" numLanes="1" speed="13" width="3.2"/>
</edges>
