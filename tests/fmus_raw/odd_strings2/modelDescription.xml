<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="odd_strings2" guid="{5b1e7d0c-93a4-4c2e-8f61-0d7a2c94be13}"
  description="A String output with a different awkward text at every step, some not UTF-8 (hand-written test model)"
  generationTool="hand-written" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="odd_strings2" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="false" canNotUseMemoryManagementFunctions="true"/>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.1"/>
  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous">
      <Real/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="text" valueReference="1" causality="output" variability="discrete" initial="calculated">
      <String/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="count" valueReference="2" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="hold" valueReference="3" causality="parameter" variability="fixed">
      <Integer start="1"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="null_at" valueReference="4" causality="parameter" variability="fixed">
      <Integer start="-1"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="fail_at" valueReference="5" causality="parameter" variability="fixed">
      <Integer start="-1"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2"/>
      <Unknown index="3"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2"/>
      <Unknown index="3"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
