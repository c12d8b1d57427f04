<?xml version="1.0" encoding="UTF-8"?>
<!-- written by avsignal.world.network.write_sources from Geometry(control_zone=400.0, box=30.0, exit_zone=400.0, v_max=13.0); do not edit -->
<nodes version="1.20" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/nodes_file.xsd">
    <node id="C" x="0" y="0" type="traffic_light" tl="C" shape="-15,-15 15,-15 15,15 -15,15"/>
    <node id="src1" x="-415" y="0" type="dead_end"/>
    <node id="dst1" x="415" y="0" type="dead_end"/>
    <node id="src2" x="0" y="-415" type="dead_end"/>
    <node id="dst2" x="0" y="415" type="dead_end"/>
    <node id="src3" x="415" y="0" type="dead_end"/>
    <node id="dst3" x="-415" y="0" type="dead_end"/>
    <node id="src4" x="0" y="415" type="dead_end"/>
    <node id="dst4" x="0" y="-415" type="dead_end"/>
</nodes>
