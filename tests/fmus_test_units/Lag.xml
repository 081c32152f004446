<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Lag" guid="{5a1c0f52-8d7e-4b0e-9a37-1c2f3e4d5b61}"
  description="complex first-order lag T x' = u - x, integrated exactly for an input that is linear in a step (tests of the master's input extrapolation)"
  numberOfEventIndicators="0" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="Lag" canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="true" maxOutputDerivativeOrder="0" canGetAndSetFMUstate="true"/>
  <ModelVariables>
    <ScalarVariable name="T" valueReference="0" causality="parameter" variability="fixed" description="time constant [s]"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="x0_re" valueReference="1" causality="parameter" variability="fixed" description="initial state, real part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="x0_im" valueReference="2" causality="parameter" variability="fixed" description="initial state, imaginary part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="u_re" valueReference="3" causality="input" variability="continuous" description="input, real part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="u_im" valueReference="4" causality="input" variability="continuous" description="input, imaginary part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="x_re" valueReference="5" causality="output" variability="continuous" initial="calculated" description="state, real part"><Real/></ScalarVariable>
    <ScalarVariable name="x_im" valueReference="6" causality="output" variability="continuous" initial="calculated" description="state, imaginary part"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="6" dependencies="2"/>
      <Unknown index="7" dependencies="3"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
