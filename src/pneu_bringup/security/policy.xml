<?xml version="1.0" encoding="UTF-8"?>
<!--
  Access-control policy of pneu-servo for SROS2 (DDS security), one enclave per process.
  Generate the permissions of a keystore from it with
    ros2 security generate_artifacts -k KEYSTORE -p policy.xml
  (or create_enclave and create_permission per enclave), then start each executable in its
  enclave /pneu_servo/NAME (the ROS argument "enclave", see doc/ros.md).
  Names without a leading slash are relative to the profile's ns; "~x" is the node's private
  name (ns/node/x). Every profile is written for an axis in the root namespace (ns="/"): for
  an axis in a namespace, copy the profiles with ns="/axis1" (doc/ros.md, section
  'Deploying on a network'). test/test_security_policy.py checks this file against what
  the nodes create, both ways.
-->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/pneu_servo/plant_sim">
      <profiles>
        <!-- the simulated axis: states out (and /clock in lockstep), valve commands in, ~/reset served -->
        <profile ns="/" node="plant_sim">
          <topics publish="ALLOW">
            <topic>state</topic>
            <topic>/clock</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>valve_command</topic>
          </topics>
          <services reply="ALLOW">
            <service>~reset</service>
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/pneu_servo/controller">
      <profiles>
        <!-- the IT2-FLC: states and setpoints in, valve commands and diagnostics out -->
        <profile ns="/" node="controller">
          <topics publish="ALLOW">
            <topic>valve_command</topic>
            <topic>controller_state</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>state</topic>
            <topic>setpoint</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/pneu_servo/sim_axis">
      <profiles>
        <!-- the simulated axis: states out (and /clock in lockstep), valve commands in, ~/reset served -->
        <profile ns="/" node="plant_sim">
          <topics publish="ALLOW">
            <topic>state</topic>
            <topic>/clock</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>valve_command</topic>
          </topics>
          <services reply="ALLOW">
            <service>~reset</service>
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
        <!-- the IT2-FLC: states and setpoints in, valve commands and diagnostics out -->
        <profile ns="/" node="controller">
          <topics publish="ALLOW">
            <topic>valve_command</topic>
            <topic>controller_state</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>state</topic>
            <topic>setpoint</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/pneu_servo/tuner">
      <profiles>
        <!-- the tuner node itself (its parameters only) -->
        <profile ns="/" node="tuner">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
        <!-- the tuner's episode runner, one per axis, in the axis' namespace: setpoints out, the axis' streams in -->
        <profile ns="/" node="tuner_episodes">
          <topics publish="ALLOW">
            <topic>setpoint</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>state</topic>
            <topic>valve_command</topic>
            <topic>controller_state</topic>
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
        <!-- the runner's service node: the controller's parameter services, plant_sim/reset and the sim's parameters -->
        <profile ns="/" node="tuner_episodes_services">
          <topics publish="ALLOW">
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>/clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
          <services request="ALLOW">
            <service>controller/describe_parameters</service>
            <service>controller/get_parameter_types</service>
            <service>controller/get_parameters</service>
            <service>controller/list_parameters</service>
            <service>controller/set_parameters</service>
            <service>controller/set_parameters_atomically</service>
            <service>plant_sim/describe_parameters</service>
            <service>plant_sim/get_parameter_types</service>
            <service>plant_sim/get_parameters</service>
            <service>plant_sim/list_parameters</service>
            <service>plant_sim/set_parameters</service>
            <service>plant_sim/set_parameters_atomically</service>
            <service>plant_sim/reset</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/pneu_servo/replay_bag">
      <profiles>
        <!-- a bag replay: setpoints and/or states out (never valve commands) -->
        <profile ns="/" node="replay_bag">
          <topics publish="ALLOW">
            <topic>setpoint</topic>
            <topic>state</topic>
            <topic>/rosout</topic>
            <topic>/parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~describe_parameters</service>
            <service>~get_parameter_types</service>
            <service>~get_parameters</service>
            <service>~get_type_description</service>
            <service>~list_parameters</service>
            <service>~set_parameters</service>
            <service>~set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
