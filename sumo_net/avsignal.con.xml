<?xml version="1.0" encoding="UTF-8"?>
<!-- written by avsignal.world.network.write_sources from Geometry(control_zone=400.0, box=30.0, exit_zone=400.0, v_max=13.0); do not edit -->
<connections version="1.20" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/connections_file.xsd">
    <connection from="in1" to="out1" fromLane="0" toLane="0"/>
    <connection from="in2" to="out2" fromLane="0" toLane="0"/>
    <connection from="in3" to="out3" fromLane="0" toLane="0"/>
    <connection from="in4" to="out4" fromLane="0" toLane="0"/>
</connections>
