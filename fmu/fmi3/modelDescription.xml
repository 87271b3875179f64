<?xml version="1.0" encoding="UTF-8"?>
<!-- Gantry-crane plant, eq. (25) of the AFSMC paper, as an FMI 3.0 Co-Simulation FMU. Written by hil/plant/crane_md.py: edit it there. -->
<fmiModelDescription
  fmiVersion="3.0"
  modelName="crane"
  instantiationToken="{dadc1363-c584-420f-bc90-641bad2cf032}"
  description="Gantry crane (trolley + pendulum payload), eq. (25), Lagrangian Coriolis term by default, tanh-smoothed Coulomb friction, fixed-step RK4"
  generationTool="crane-hil (hand-written C; model description from hil/plant/crane_md.py)"
  variableNamingConvention="flat">

  <CoSimulation modelIdentifier="crane" needsExecutionTool="false"
    canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="false"
    canSerializeFMUState="false" providesDirectionalDerivatives="false"
    providesAdjointDerivatives="false" providesPerElementDependencies="false"
    canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0"
    providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false"
    canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false"
    providesEvaluateDiscreteStates="false"/>

  <UnitDefinitions>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N.m.s/rad"><BaseUnit kg="1" m="2" s="-1" rad="-1"/></Unit>
  </UnitDefinitions>

  <LogCategories>
    <Category name="logEvents" description="Lifecycle: instantiation, initialisation, reset (enabled by loggingOn / SetDebugLogging)"/>
    <Category name="logStatusError" description="Why a call returned an error (always reported)"/>
  </LogCategories>

  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.001"/>

  <ModelVariables>
    <Float64 name="time" valueReference="22" causality="independent" variability="continuous" description="Simulation time" unit="s"/>
    <Float64 name="M" valueReference="0" causality="parameter" variability="fixed" initial="exact"
      description="Trolley mass M, must be &gt; 0" start="2.70" unit="kg"/>
    <Float64 name="l" valueReference="1" causality="parameter" variability="fixed" initial="exact"
      description="Rope length l, must be &gt; 0" start="0.795" unit="m"/>
    <Float64 name="g0" valueReference="2" causality="parameter" variability="fixed" initial="exact"
      description="Gravitational acceleration g0, must be &gt;= 0" start="9.8065" unit="m/s2"/>
    <Float64 name="B_x" valueReference="3" causality="parameter" variability="fixed" initial="exact"
      description="Trolley viscous friction coefficient B_x, must be &gt;= 0" start="0.17" unit="N.s/m"/>
    <Float64 name="B_phi" valueReference="4" causality="parameter" variability="fixed" initial="exact"
      description="Sway viscous friction coefficient B_phi, must be &gt;= 0" start="0.04" unit="N.m.s/rad"/>
    <Float64 name="P_x" valueReference="5" causality="parameter" variability="fixed" initial="exact"
      description="Trolley Coulomb friction P_x (applied as P_x tanh(x_dot/v_eps)), must be &gt;= 0" start="0.90" unit="N"/>
    <Float64 name="P_phi" valueReference="6" causality="parameter" variability="fixed" initial="exact"
      description="Sway Coulomb friction P_phi (applied as P_phi tanh(phi_dot/v_eps)), must be &gt;= 0" start="0.45" unit="N.m"/>
    <Float64 name="v_eps" valueReference="7" causality="parameter" variability="fixed" initial="exact"
      description="Velocity scale of the smoothed sign(v) = tanh(v/v_eps), in m/s for x_dot and rad/s for phi_dot, must be &gt; 0" start="1e-3"/>
    <Int32 name="coriolis_form" valueReference="8" causality="parameter" variability="fixed" initial="exact"
      description="Coriolis term C of eq. (25): 0 = -m l sin(phi) phi_dot^2 (Euler-Lagrange), 1 = -m l sin(phi) x_dot phi_dot (as printed)" start="0" min="0" max="1"/>
    <Float64 name="h_max" valueReference="9" causality="parameter" variability="fixed" initial="exact"
      description="Largest RK4 substep; a step of h takes ceil(h/h_max) equal substeps, must be &gt; 0" start="1e-4" unit="s"/>
    <Float64 name="x0" valueReference="10" causality="parameter" variability="fixed" initial="exact"
      description="Initial trolley position" start="0" unit="m"/>
    <Float64 name="phi0" valueReference="11" causality="parameter" variability="fixed" initial="exact"
      description="Initial sway angle" start="0.2" unit="rad"/>
    <Float64 name="x_dot0" valueReference="12" causality="parameter" variability="fixed" initial="exact"
      description="Initial trolley velocity" start="0" unit="m/s"/>
    <Float64 name="phi_dot0" valueReference="13" causality="parameter" variability="fixed" initial="exact"
      description="Initial sway rate" start="0" unit="rad/s"/>
    <Float64 name="force" valueReference="14" causality="input" variability="continuous"
      description="Trolley driving force u (F_x)" start="0" unit="N"/>
    <Float64 name="eta_x" valueReference="15" causality="input" variability="continuous"
      description="Disturbance eta_x on the trolley row of eq. (25)" start="0" unit="N"/>
    <Float64 name="eta_phi" valueReference="16" causality="input" variability="continuous"
      description="Disturbance eta_phi on the sway row of eq. (25)" start="0" unit="N.m"/>
    <Float64 name="payload_mass" valueReference="17" causality="input" variability="continuous"
      description="Payload mass m, must be &gt; 0" start="2.24" unit="kg"/>
    <Float64 name="x" valueReference="18" causality="output" variability="continuous" initial="calculated"
      description="Trolley position" unit="m"/>
    <Float64 name="phi" valueReference="19" causality="output" variability="continuous" initial="calculated"
      description="Sway angle of the rope from the vertical" unit="rad"/>
    <Float64 name="x_dot" valueReference="20" causality="output" variability="continuous" initial="calculated"
      description="Trolley velocity" unit="m/s"/>
    <Float64 name="phi_dot" valueReference="21" causality="output" variability="continuous" initial="calculated"
      description="Sway rate" unit="rad/s"/>
  </ModelVariables>

  <ModelStructure>
    <Output valueReference="18" dependencies=""/>
    <Output valueReference="19" dependencies=""/>
    <Output valueReference="20" dependencies=""/>
    <Output valueReference="21" dependencies=""/>
    <InitialUnknown valueReference="18" dependencies="10"/>
    <InitialUnknown valueReference="19" dependencies="11"/>
    <InitialUnknown valueReference="20" dependencies="12"/>
    <InitialUnknown valueReference="21" dependencies="13"/>
  </ModelStructure>

</fmiModelDescription>
