within MuscleFatigue;
model Marion2013Stimulated "Marion et al. (2013) muscle driven by a stimulation signal, with the knee angle and velocity as inputs from a leg model"
  extends PartialDingStimulated(tau_c=0.020, A_rest=2100, Km_rest=0.352, tau1_rest=0.0361, tau2=0.0521,
    tau_fat=99.4, alpha_A=-0.0403, alpha_Km=1.36e-6, alpha_tau1=2.93e-6, R0_coupled=1, r0_km=2);
  parameter Real a_theta(unit="1/rad2") = -1.4739800511552732 "Quadratic coefficient of the force-angle factor (-0.000449 1/deg2)";
  parameter Real b_theta(unit="1/rad") = 1.970974815250032 "Linear coefficient of the force-angle factor (0.0344 1/deg)";
  parameter Real V1(unit="N/rad2") = 1217.921155854357 "Scale of the force-velocity term G (0.371 N/deg2)";
  parameter Real V2(unit="1/rad") = 1.3120733508495852 "Decay of the force-velocity term G with the angle (0.0229 1/deg)";
  input Real theta(unit="rad", displayUnit="deg", start=1.5707963267948966) "Knee flexion angle theta, from the leg (90 deg: leg hanging at rest)";
  input Real omega(unit="rad/s", displayUnit="deg/s", start=0) "Angular velocity of the knee, from the leg";
  output Real angleFactor(unit="1") "Force-angle factor 1 + a_theta*(pi/2 - theta)^2 + b_theta*(pi/2 - theta)";
  output Real G(unit="N/s") "Force-velocity term V1*theta*exp(-V2*theta)*omega added to the force scale";
equation
  gain = eta;
  pulseForceFactor = 1;
  angleFactor = 1 + a_theta*(1.5707963267948966 - theta)^2 + b_theta*(1.5707963267948966 - theta);
  G = V1*theta*exp(-V2*theta)*omega;
  forceScale = A*forceFactor*angleFactor + G;
  annotation(
    __FatigueOpt(objectives={"F", "CN", "A", "Km", "tau1"}),
    Documentation(info="<html>
<p>The muscle of <code>Marion2013</code> with the pulse train as a signal and the leg as a
separate block (<code>KneeLeg</code>): each rising edge of the Boolean input
<code>pulse</code> fires a pulse of amplitude <code>eta</code>, and the knee angle
<code>theta</code> and velocity <code>omega</code> come in as inputs, so that a leg model
(or a measured motion) drives the force-angle and force-velocity terms:
forceScale = A*angleFactor(theta) + G(theta, omega). The equations and values are those of
PartialMarion2013 (see there); the leg's are in KneeLeg. Connected as in
Examples.ClosedLoopLeg it gives Marion2013 driven by the same pulses.</p>
</html>"));
end Marion2013Stimulated;
