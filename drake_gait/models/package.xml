<?xml version="1.0"?>
<package format="2">
  <name>drake_gait</name>
  <version>0.1.0</version>
  <description>Models of the drake-gait hand.</description>
  <maintainer email="drake-gait@example.com">drake-gait</maintainer>
  <license>BSD-3-Clause</license>
</package>
