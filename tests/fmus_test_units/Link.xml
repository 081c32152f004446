<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Link" guid="{9e3b7d14-2c6a-4f81-b0d5-7a8e6c4f2a93}"
  description="algebraic coupling of two lags: ua = s ga yb, ub = s gb ya (tests of the master's input extrapolation)"
  numberOfEventIndicators="0" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="Link" canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="true" maxOutputDerivativeOrder="0" canGetAndSetFMUstate="true"/>
  <ModelVariables>
    <ScalarVariable name="ga_re" valueReference="0" causality="parameter" variability="fixed" description="gain to lag a, real part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="ga_im" valueReference="1" causality="parameter" variability="fixed" description="gain to lag a, imaginary part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="gb_re" valueReference="2" causality="parameter" variability="fixed" description="gain to lag b, real part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="gb_im" valueReference="3" causality="parameter" variability="fixed" description="gain to lag b, imaginary part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="rate" valueReference="4" causality="parameter" variability="fixed" description="the rate output r"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="ya_re" valueReference="5" causality="input" variability="continuous" description="output of lag a, real part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="ya_im" valueReference="6" causality="input" variability="continuous" description="output of lag a, imaginary part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="yb_re" valueReference="7" causality="input" variability="continuous" description="output of lag b, real part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="yb_im" valueReference="8" causality="input" variability="continuous" description="output of lag b, imaginary part"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="s" valueReference="9" causality="input" variability="continuous" description="scale of both gains (switched by events)"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="ua_re" valueReference="10" causality="output" variability="continuous" initial="calculated" description="input of lag a, real part"><Real/></ScalarVariable>
    <ScalarVariable name="ua_im" valueReference="11" causality="output" variability="continuous" initial="calculated" description="input of lag a, imaginary part"><Real/></ScalarVariable>
    <ScalarVariable name="ub_re" valueReference="12" causality="output" variability="continuous" initial="calculated" description="input of lag b, real part"><Real/></ScalarVariable>
    <ScalarVariable name="ub_im" valueReference="13" causality="output" variability="continuous" initial="calculated" description="input of lag b, imaginary part"><Real/></ScalarVariable>
    <ScalarVariable name="r" valueReference="14" causality="output" variability="continuous" initial="calculated" description="the rate (= parameter rate)"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="11" dependencies="8 9 10"/>
      <Unknown index="12" dependencies="8 9 10"/>
      <Unknown index="13" dependencies="6 7 10"/>
      <Unknown index="14" dependencies="6 7 10"/>
      <Unknown index="15" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="11"/>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
