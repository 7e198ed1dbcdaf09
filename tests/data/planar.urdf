<?xml version="1.0"?>
<robot name="planar">
  <link name="base"/><link name="a"/>
  <joint name="slider" type="planar"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/></joint>
</robot>
