<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="StatusFmu"
    guid="{5a7c3b0e-1f2d-4e6a-9b8c-0d1e2f3a4b5c}"
    description="Fails with a chosen FMI status and records every call (tests/fault_fmus)"
    generationTool="tests/fault_fmus/status_fmu.c" variableNamingConvention="structured"
    numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="StatusFmu" canHandleVariableCommunicationStepSize="true"/>
  <TypeDefinitions>
    <SimpleType name="EndPoint">
      <Enumeration>
        <Item name="step end" value="1" description="fmi2LastSuccessfulTime = t + h"/>
        <Item name="inside the step" value="2" description="fmi2LastSuccessfulTime = t + h/2"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous"
        initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="fail_at" valueReference="2" causality="parameter" variability="fixed"
        initial="exact">
      <Real start="1e300"/>
    </ScalarVariable>
    <ScalarVariable name="fail_status" valueReference="3" causality="parameter"
        variability="fixed" initial="exact">
      <Integer start="3"/>
    </ScalarVariable>
    <ScalarVariable name="fail_in" valueReference="4" causality="parameter" variability="fixed"
        initial="exact">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="call_log" valueReference="5" causality="parameter" variability="fixed"
        initial="exact">
      <String start=""/>
    </ScalarVariable>
    <ScalarVariable name="end_at" valueReference="6" causality="parameter" variability="fixed"
        initial="exact">
      <Real start="1e300"/>
    </ScalarVariable>
    <ScalarVariable name="end_point" valueReference="7" causality="parameter"
        variability="fixed" initial="exact">
      <Enumeration declaredType="EndPoint" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="limit" valueReference="8" variability="constant">
      <Real start="1"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
