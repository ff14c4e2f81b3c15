<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="all_types3" instantiationToken="{5b0c5bd2-5d8c-4a36-9c2e-1f3a7d0e6a31}"
  description="Feedthrough of every FMI 3.0 type: T_output = T_input, and a T_parameter (hand-written test model)"
  generationTool="hand-written" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="all_types3" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="false" hasEventMode="false" providesIntermediateUpdate="false"/>
  <UnitDefinitions>
    <Unit name="s"/>
  </UnitDefinitions>
  <TypeDefinitions>
    <EnumerationType name="Option">
      <Item name="Option1" value="1" description="First option"/>
      <Item name="Option2" value="2" description="Second option"/>
      <Item name="Option3" value="3" description="Third option"/>
    </EnumerationType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"/>
    <Float32 name="Float32_parameter" valueReference="11" causality="parameter" variability="tunable" start="0.25"/>
    <Float32 name="Float32_input" valueReference="12" causality="input" variability="continuous" start="0.1"/>
    <Float32 name="Float32_output" valueReference="13" causality="output" variability="continuous"/>
    <Float64 name="Float64_parameter" valueReference="21" causality="parameter" variability="tunable" start="0.5"/>
    <Float64 name="Float64_input" valueReference="22" causality="input" variability="continuous" start="0.1"/>
    <Float64 name="Float64_output" valueReference="23" causality="output" variability="continuous"/>
    <Int8 name="Int8_parameter" valueReference="31" causality="parameter" variability="tunable" start="-8"/>
    <Int8 name="Int8_input" valueReference="32" causality="input" variability="discrete" start="-128"/>
    <Int8 name="Int8_output" valueReference="33" causality="output" variability="discrete"/>
    <UInt8 name="UInt8_parameter" valueReference="41" causality="parameter" variability="tunable" start="8"/>
    <UInt8 name="UInt8_input" valueReference="42" causality="input" variability="discrete" start="255"/>
    <UInt8 name="UInt8_output" valueReference="43" causality="output" variability="discrete"/>
    <Int16 name="Int16_parameter" valueReference="51" causality="parameter" variability="tunable" start="-16"/>
    <Int16 name="Int16_input" valueReference="52" causality="input" variability="discrete" start="-32768"/>
    <Int16 name="Int16_output" valueReference="53" causality="output" variability="discrete"/>
    <UInt16 name="UInt16_parameter" valueReference="61" causality="parameter" variability="tunable" start="16"/>
    <UInt16 name="UInt16_input" valueReference="62" causality="input" variability="discrete" start="65535"/>
    <UInt16 name="UInt16_output" valueReference="63" causality="output" variability="discrete"/>
    <Int32 name="Int32_parameter" valueReference="71" causality="parameter" variability="tunable" start="-32"/>
    <Int32 name="Int32_input" valueReference="72" causality="input" variability="discrete" start="-2147483648"/>
    <Int32 name="Int32_output" valueReference="73" causality="output" variability="discrete"/>
    <UInt32 name="UInt32_parameter" valueReference="81" causality="parameter" variability="tunable" start="32"/>
    <UInt32 name="UInt32_input" valueReference="82" causality="input" variability="discrete" start="4294967295"/>
    <UInt32 name="UInt32_output" valueReference="83" causality="output" variability="discrete"/>
    <Int64 name="Int64_parameter" valueReference="91" causality="parameter" variability="tunable" start="-64"/>
    <Int64 name="Int64_input" valueReference="92" causality="input" variability="discrete" start="-9223372036854775808"/>
    <Int64 name="Int64_output" valueReference="93" causality="output" variability="discrete"/>
    <UInt64 name="UInt64_parameter" valueReference="101" causality="parameter" variability="tunable" start="64"/>
    <UInt64 name="UInt64_input" valueReference="102" causality="input" variability="discrete" start="18446744073709551615"/>
    <UInt64 name="UInt64_output" valueReference="103" causality="output" variability="discrete"/>
    <Boolean name="Boolean_parameter" valueReference="111" causality="parameter" variability="tunable" start="true"/>
    <Boolean name="Boolean_input" valueReference="112" causality="input" variability="discrete" start="false"/>
    <Boolean name="Boolean_output" valueReference="113" causality="output" variability="discrete"/>
    <String name="String_parameter" valueReference="121" causality="parameter" variability="tunable">
      <Start value="Set me!"/>
    </String>
    <String name="String_input" valueReference="122" causality="input" variability="discrete">
      <Start value='a, "quoted" text'/>
    </String>
    <String name="String_output" valueReference="123" causality="output" variability="discrete"/>
    <Binary name="Binary_parameter" valueReference="131" causality="parameter" variability="tunable">
      <Start value="dead"/>
    </Binary>
    <Binary name="Binary_input" valueReference="132" causality="input" variability="discrete">
      <Start value="0001ff"/>
    </Binary>
    <Binary name="Binary_output" valueReference="133" causality="output" variability="discrete"/>
    <Enumeration name="Enumeration_parameter" valueReference="141" causality="parameter" variability="tunable" declaredType="Option" start="2"/>
    <Enumeration name="Enumeration_input" valueReference="142" causality="input" variability="discrete" declaredType="Option" start="1"/>
    <Enumeration name="Enumeration_output" valueReference="143" causality="output" variability="discrete" declaredType="Option"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="13" dependencies="12"/>
    <Output valueReference="23" dependencies="22"/>
    <Output valueReference="33" dependencies="32"/>
    <Output valueReference="43" dependencies="42"/>
    <Output valueReference="53" dependencies="52"/>
    <Output valueReference="63" dependencies="62"/>
    <Output valueReference="73" dependencies="72"/>
    <Output valueReference="83" dependencies="82"/>
    <Output valueReference="93" dependencies="92"/>
    <Output valueReference="103" dependencies="102"/>
    <Output valueReference="113" dependencies="112"/>
    <Output valueReference="123" dependencies="122"/>
    <Output valueReference="133" dependencies="132"/>
    <Output valueReference="143" dependencies="142"/>
    <InitialUnknown valueReference="13" dependencies="12"/>
    <InitialUnknown valueReference="23" dependencies="22"/>
    <InitialUnknown valueReference="33" dependencies="32"/>
    <InitialUnknown valueReference="43" dependencies="42"/>
    <InitialUnknown valueReference="53" dependencies="52"/>
    <InitialUnknown valueReference="63" dependencies="62"/>
    <InitialUnknown valueReference="73" dependencies="72"/>
    <InitialUnknown valueReference="83" dependencies="82"/>
    <InitialUnknown valueReference="93" dependencies="92"/>
    <InitialUnknown valueReference="103" dependencies="102"/>
    <InitialUnknown valueReference="113" dependencies="112"/>
    <InitialUnknown valueReference="123" dependencies="122"/>
    <InitialUnknown valueReference="133" dependencies="132"/>
    <InitialUnknown valueReference="143" dependencies="142"/>
  </ModelStructure>
</fmiModelDescription>
