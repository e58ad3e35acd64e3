<?xml version="1.0"?>
<package format="2">
  <name>ffsat_drake</name>
  <version>0.1.0</version>
  <description>Free-floating satellite with a 3R manipulator (models for ffsat_drake).</description>
  <maintainer email="ffsat-drake@example.invalid">ffsat_drake</maintainer>
  <license>MIT</license>
</package>
