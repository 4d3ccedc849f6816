<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>
    The messages of tf2 (/tf and /tf_static) with the definitions of ROS 2 Jazzy's tf2_msgs, built at set-up
    from their .msg files because no wheel of tf2_msgs exists on PyPI (scripts/build-tf2-msgs.sh).
    Messages only: TFMessage and TF2Error; the services and the action of the upstream package are left out.
  </description>
  <maintainer email="eventbot@example.invalid">eventbot</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
