<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="early_decay" instantiationToken="{8d0c5b6a-2f4e-4a57-b1c3-6e9f0a7d2b44}"
  description="x' = -x, x(0) = x0, stepped exactly; a step stops early at t_end (and asks to terminate) or at t_early (hand-written test model)"
  generationTool="hand-written">
  <CoSimulation modelIdentifier="early_decay" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="false" hasEventMode="false" providesIntermediateUpdate="false"/>
  <UnitDefinitions>
    <Unit name="s"/>
  </UnitDefinitions>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"/>
    <Float64 name="x" valueReference="1" description="The decaying state" causality="output" variability="continuous"
      initial="calculated"/>
    <Float64 name="x0" valueReference="2" description="Initial value of x" causality="parameter"
      variability="fixed" start="1"/>
    <Float64 name="t_end" valueReference="3" description="Stop there, return early and ask to terminate"
      causality="parameter" variability="fixed" unit="s" start="1e300"/>
    <Float64 name="t_early" valueReference="4" description="Return early there without terminating (breaks the standard when early return is not allowed)"
      causality="parameter" variability="fixed" unit="s" start="1e300"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
    <InitialUnknown valueReference="1"/>
  </ModelStructure>
</fmiModelDescription>
