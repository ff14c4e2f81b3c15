<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="array_decay" instantiationToken="{3b1f6f0e-8a51-4c43-9c55-2f7e1d9a4c21}"
  description="n decoupled decays x[i]' = -(i + 1) x[i], x[i](0) = x0; n is a structural parameter (hand-written test model)"
  generationTool="hand-written" variableNamingConvention="structured">
  <ModelExchange modelIdentifier="array_decay" canGetAndSetFMUState="false" needsCompletedIntegratorStep="false"/>
  <CoSimulation modelIdentifier="array_decay" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="false" hasEventMode="false" providesIntermediateUpdate="false"/>
  <UnitDefinitions>
    <Unit name="s"/>
  </UnitDefinitions>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"/>
    <UInt64 name="n" valueReference="1" description="Number of states" causality="structuralParameter"
      variability="fixed" start="2" min="1" max="8"/>
    <Float64 name="x0" valueReference="4" description="Initial value of every state" causality="parameter"
      variability="fixed" start="1"/>
    <Float64 name="x" valueReference="2" description="States" causality="output" variability="continuous"
      initial="calculated">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="der(x)" valueReference="3" description="Derivatives of the states" causality="local"
      variability="continuous" initial="calculated" derivative="2">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="t_end" valueReference="6" description="Co-simulation: stop there, return early and ask to terminate"
      causality="parameter" variability="fixed" unit="s" start="1e300"/>
    <Float64 name="t_early" valueReference="7" description="Co-simulation: return early there without terminating (breaks the standard when early return is not allowed)"
      causality="parameter" variability="fixed" unit="s" start="1e300"/>
    <Float64 name="sum" valueReference="5" description="Sum of the states" causality="output" variability="continuous"
      initial="calculated"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2"/>
    <Output valueReference="5"/>
    <ContinuousStateDerivative valueReference="3"/>
    <InitialUnknown valueReference="2"/>
    <InitialUnknown valueReference="3"/>
    <InitialUnknown valueReference="5"/>
  </ModelStructure>
</fmiModelDescription>
