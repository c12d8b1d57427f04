<?xml version="1.0" encoding="UTF-8"?>
<!-- written by avsignal.world.network.write_sources from Geometry(control_zone=400.0, box=30.0, exit_zone=400.0, v_max=13.0); do not edit -->
<tlLogics version="1.20" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/tllogic_file.xsd">
    <tlLogic id="C" type="static" programID="0" offset="3">
        <phase duration="12" state="GrGr"/>
        <phase duration="3" state="yryr"/>
        <phase duration="12" state="rGrG"/>
        <phase duration="3" state="ryry"/>
    </tlLogic>
    <connection from="in1" to="out1" fromLane="0" toLane="0" tl="C" linkIndex="0"/>
    <connection from="in2" to="out2" fromLane="0" toLane="0" tl="C" linkIndex="1"/>
    <connection from="in3" to="out3" fromLane="0" toLane="0" tl="C" linkIndex="2"/>
    <connection from="in4" to="out4" fromLane="0" toLane="0" tl="C" linkIndex="3"/>
</tlLogics>
