<?xml version="1.0"?>
<package format="2">
  <name>tiltrack_models</name>
  <version>0.1.0</version>
  <description>tiltrack's models: the KR6 stand-in (kr6/), workpieces and textures.</description>
  <maintainer email="tiltrack@example.com">tiltrack</maintainer>
  <license>BSD-3-Clause</license>
</package>
