<?xml version="1.0"?>
<!-- Drake package manifest: lets model files and scenario directives say package://tai_drake/models/... -->
<package format="2">
  <name>tai_drake</name>
  <version>0.1.0</version>
  <description>Models (our own PR2 and the task scenes) of the tai_drake project.</description>
  <maintainer email="maintainers@tai-drake.invalid">tai_drake maintainers</maintainer>
  <license>BSD-3-Clause</license>
</package>
