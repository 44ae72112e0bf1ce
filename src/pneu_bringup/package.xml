<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pneu_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of a simulated pneu-servo axis (plant_sim + controller): the sim_axis supervisor or composed process, and the sim_axis launch file.</description>
  <maintainer email="pneu-servo@example.com">pneu-servo developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>pneu_util</exec_depend>
  <exec_depend>pneu_plant_sim</exec_depend>
  <exec_depend>it2flc_controller</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
