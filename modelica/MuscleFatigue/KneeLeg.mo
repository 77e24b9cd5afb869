within MuscleFatigue;
block KneeLeg "The shank swinging about the knee under the quadriceps force, its weight and an external load (Marion et al. 2013)"
  parameter Real L_I(unit="rad/(s2.N)") = 0.17191493132144145 "Moment arm over moment of inertia L/I: angular acceleration per newton (9.85 deg/(s2.N))";
  parameter Types.Force FM = 247.5 "Force that holds the leg's weight with the shank horizontal";
  parameter Real lambda(unit="rad", displayUnit="deg") = 0 "Angle added to theta in the gravity term (the thigh's inclination; 0: horizontal thigh)";
  input Types.Force F(start=0) "Force of the quadriceps, at the muscle's moment arm";
  input Types.Force F_load(start=0) "External load at the ankle, as a force at the muscle's moment arm";
  output Real theta(unit="rad", displayUnit="deg", start=1.5707963267948966, fixed=true) "Knee flexion angle theta (90 deg: leg hanging at rest)";
  output Real omega(unit="rad/s", displayUnit="deg/s", start=0, fixed=true) "Angular velocity dtheta/dt of the knee";
equation
  der(theta) = omega;
  der(omega) = L_I*((F_load + FM)*cos(theta + lambda) - F);
  annotation(Documentation(info="<html>
<p>The leg of PartialMarion2013 as its own block (and FMU), for a muscle that takes the
angle and velocity as inputs (Marion2013Stimulated):</p>
<pre>
d2theta/dt2 = L_I*((F_load + FM)*cos(theta + lambda) - F)
</pre>
<p>Values and units as in PartialMarion2013 (see there).</p>
</html>"));
end KneeLeg;
