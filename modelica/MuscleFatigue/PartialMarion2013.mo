within MuscleFatigue;
partial model PartialMarion2013 "Marion et al. (2013) force-motion model of the knee on the Ding pulse train: the leg's equations the Marion 2013 models share"
  extends PartialDingPulseTrain(tau_c=0.020, A_rest=2100, Km_rest=0.352, tau1_rest=0.0361, tau2=0.0521,
    tau_fat=99.4, alpha_A=-0.0403, alpha_Km=1.36e-6, alpha_tau1=2.93e-6, R0_coupled=1, r0_km=2);
  parameter Real a_theta(unit="1/rad2") = -1.4739800511552732 "Quadratic coefficient of the force-angle factor (-0.000449 1/deg2)";
  parameter Real b_theta(unit="1/rad") = 1.970974815250032 "Linear coefficient of the force-angle factor (0.0344 1/deg)";
  parameter Real V1(unit="N/rad2") = 1217.921155854357 "Scale of the force-velocity term G (0.371 N/deg2)";
  parameter Real V2(unit="1/rad") = 1.3120733508495852 "Decay of the force-velocity term G with the angle (0.0229 1/deg)";
  parameter Real L_I(unit="rad/(s2.N)") = 0.17191493132144145 "Moment arm over moment of inertia L/I: angular acceleration per newton (9.85 deg/(s2.N))";
  parameter Types.Force FM = 247.5 "Force that holds the leg's weight with the shank horizontal";
  parameter Real lambda(unit="rad", displayUnit="deg") = 0 "Angle added to theta in the gravity term (the thigh's inclination; 0: horizontal thigh)";
  input Types.Force F_load(start=0) "External load at the ankle, as a force at the muscle's moment arm";
  output Real theta(unit="rad", displayUnit="deg", start=1.5707963267948966, fixed=true) "Knee flexion angle theta (90 deg: leg hanging at rest)";
  output Real omega(unit="rad/s", displayUnit="deg/s", start=0, fixed=true) "Angular velocity dtheta/dt of the knee";
  output Real angleFactor(unit="1") "Force-angle factor 1 + a_theta*(pi/2 - theta)^2 + b_theta*(pi/2 - theta)";
  output Real G(unit="N/s") "Force-velocity term V1*theta*exp(-V2*theta)*omega added to the force scale";
equation
  angleFactor = 1 + a_theta*(1.5707963267948966 - theta)^2 + b_theta*(1.5707963267948966 - theta);
  G = V1*theta*exp(-V2*theta)*omega;
  der(theta) = omega;
  der(omega) = L_I*((F_load + FM)*cos(theta + lambda) - F);
  annotation(Documentation(info="<html>
<p>M. S. Marion, A. S. Wexler, M. L. Hull, <i>Predicting non-isometric fatigue induced by
electrical stimulation pulse trains as a function of pulse duration</i>, J. NeuroEng.
Rehabil. 10 (2013) 13, as implemented by cocofest (pyomeca/cocofest,
<code>cocofest/models/marion2013/marion2013.py</code>, Marion2013ModelFrequency, and
<code>marion2013_with_fatigue.py</code>). The seated leg swings about the knee:</p>
<pre>
forceScale = A*(1 + a_theta*(90deg - theta)^2 + b_theta*(90deg - theta))*w + G,   w = 1 or the width factor
G          = V1*theta*exp(-V2*theta)*dtheta/dt
d2theta/dt2 = L_I*((F_load + FM)*cos(theta + lambda) - F)
</pre>
<p>on the equations of PartialDingPulseTrain (R0 = Km + r0_km). A is the fatigue state at
90 deg (the article's A90). Values (cocofest's defaults, citing the article's figure 3):
A_rest = 2100 N/s (cocofest: \"using same default as Ding's a_scale\"), tau1_rest = 0.0361 s,
tau2 = 0.0521 s, Km_rest = 0.352, tau_c = 0.020 s, r0_km = 2, a_theta = -0.000449 1/deg2,
b_theta = 0.0344 1/deg, V1 = 0.371 N/deg2, V2 = 0.0229 1/deg, L_I = 9.85, FM = 247.5 N;
fatigue: alpha_A = -4.03e-2 1/s2, tau_fat = 99.4 s, alpha_tau1 = 2.93e-6 1/N, alpha_Km =
1.36e-6 1/(N.s) (cocofest removed the article's minus signs of alpha_tau1 and alpha_Km, and
so does this model). The article eliminated beta_A and beta_Km (the velocity terms of the
fatigue of A and Km).</p>
<p>Units: the article works in degrees. Here theta is in rad: a_theta, b_theta, V1 and V2
are the article's values times (180/pi)^2 or 180/pi. cocofest multiplies L_I = 9.85 by a
force in N and adds the result to an angle in degrees, so L_I is 9.85 deg/(s2.N) =
0.171915 rad/(s2.N); with FM = 247.5 N the hanging leg then swings at
sqrt(L_I*FM)/(2 pi) = 1.04 Hz, the pendulum frequency of a human shank (read as 9.85 rad it
would swing at 7.9 Hz).</p>
<p>Differences from cocofest, each because cocofest's form cannot be the article's:
(1) cocofest sets lambda = 90 deg - theta, which makes cos(theta + lambda) = 0 and removes
gravity from the motion; lambda is a constant angle here, 0 for a horizontal thigh, so the
leg hangs at rest at 90 deg and an unstimulated leg lifted from there falls back.
(2) cocofest's fatigue variant computes the force scale from A_rest, not from the fatigue
state A90, so A's fatigue never reaches the force; here the state A scales the force.
(3) The article's velocity term of the fatigue of tau1, beta_tau1*dtheta/dt*F (cocofest:
beta_tau1 = 8.54e-7 s/(deg.N)), is left out: PartialDingPulseTrain's equation for tau1 has
no place for it (to be added there as a velocity-dependent coefficient).
theta is not bounded: no joint limit is modelled, as in the article and cocofest. The
angles are in rad with displayUnit=\"deg\" (omega: \"deg/s\").</p>
</html>"));
end PartialMarion2013;
