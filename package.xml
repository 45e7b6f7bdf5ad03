<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pm5dyn_ros</name>
  <version>0.1.0</version>
  <description>
    Real-time feedforward inverse dynamics of the 4-UPS-UPU 5-DOF parallel machine tool
    (Chen, Feng and Zhao 2013): the five actuator forces and the UPU constraint torque from
    the desired platform motion and the external wrench, as a ROS 2 node, an offline
    rosbag2 replay tool and a Python library.
  </description>
  <maintainer email="maintainers@pm5dyn-ros.invalid">pm5dyn_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- The compiled dynamics kernel (pm5dyn_ros/core/_kernel.c, an optional extension:
       without a compiler the Python implementation runs). -->
  <build_depend>python3-dev</build_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- The identification (pm5dyn_ros/ident); its physically consistent fit needs cvxpy
       with the Clarabel solver, pip only (a pip rosdep key, like rosbags below). -->
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-cvxpy-pip</exec_depend>
  <!-- The offline tools' bag I/O: a pip rosdep key. On a system Python with PEP 668
       rosdep's pip install needs a venv that sees the system site packages (README). -->
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>pinocchio</test_depend>
  <test_depend>launch_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
