<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="all_types2" guid="{1f0e0c2a-7c2b-4d55-8d1e-3a9b2f6c4e70}"
  description="Feedthrough of every FMI 2.0 type: T_output = T_input, and a T_parameter (hand-written test model)"
  generationTool="hand-written" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="all_types2" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="false" canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="s"/>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Option">
      <Enumeration>
        <Item name="Option1" value="1" description="First option"/>
        <Item name="Option2" value="2" description="Second option"/>
        <Item name="Option3" value="3" description="Third option"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous">
      <Real unit="s"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="Real_parameter" valueReference="11" causality="parameter" variability="tunable">
      <Real start="0.5"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="Real_input" valueReference="12" causality="input" variability="continuous">
      <Real start="0.1"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="Real_output" valueReference="13" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="Integer_parameter" valueReference="21" causality="parameter" variability="tunable">
      <Integer start="-32"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="Integer_input" valueReference="22" causality="input" variability="discrete">
      <Integer start="-2147483648"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="Integer_output" valueReference="23" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="Boolean_parameter" valueReference="31" causality="parameter" variability="tunable">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="Boolean_input" valueReference="32" causality="input" variability="discrete">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="Boolean_output" valueReference="33" causality="output" variability="discrete" initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="String_parameter" valueReference="41" causality="parameter" variability="tunable">
      <String start="Set me!"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="String_input" valueReference="42" causality="input" variability="discrete">
      <String start='a, "quoted" text'/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="String_output" valueReference="43" causality="output" variability="discrete" initial="calculated">
      <String/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="Enumeration_parameter" valueReference="51" causality="parameter" variability="tunable">
      <Enumeration declaredType="Option" start="2"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="Enumeration_input" valueReference="52" causality="input" variability="discrete">
      <Enumeration declaredType="Option" start="1"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="Enumeration_output" valueReference="53" causality="output" variability="discrete" initial="calculated">
      <Enumeration declaredType="Option"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4" dependencies="3" dependenciesKind="dependent"/>
      <Unknown index="7" dependencies="6" dependenciesKind="dependent"/>
      <Unknown index="10" dependencies="9" dependenciesKind="dependent"/>
      <Unknown index="13" dependencies="12" dependenciesKind="dependent"/>
      <Unknown index="16" dependencies="15" dependenciesKind="dependent"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="4" dependencies="3"/>
      <Unknown index="7" dependencies="6"/>
      <Unknown index="10" dependencies="9"/>
      <Unknown index="13" dependencies="12"/>
      <Unknown index="16" dependencies="15"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
