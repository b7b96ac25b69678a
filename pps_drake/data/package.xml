<?xml version="1.0"?>
<package format="2">
  <name>pps_drake</name>
  <version>0.1.0</version>
  <description>Models of the pps_drake workcell: Baxter, the table and the tabletop objects.</description>
  <maintainer email="pps-drake@example.org">pps_drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
