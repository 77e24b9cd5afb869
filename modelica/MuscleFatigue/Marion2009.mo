within MuscleFatigue;
model Marion2009 "Marion et al. (2009) force-fatigue model of the quadriceps at a given knee angle"
  extends PartialDingPulseTrain(tau_c=0.020, A_rest=1473, Km_rest=0.128, tau1_rest=0.04298, tau2=0.10536,
    tau_fat=97.48, alpha_A=-0.2006, alpha_Km=6.269e-5, alpha_tau1=1.563e-4, R0_coupled=1, r0_km=1.168);
  parameter Real theta(unit="rad", displayUnit="deg", min=0, max=1.9198621771937625) = 1.5707963267948966 "Knee flexion angle theta (0: extended, 90 deg: flexed)";
  parameter Real theta_star(unit="rad", displayUnit="deg") = 1.5707963267948966 "Reference angle theta* at which A_rest, Km_rest, tau1_rest, tau2 were identified (90 deg)";
  parameter Real a_theta(unit="1/rad2") = -1.4739800511552732 "Quadratic coefficient of the force-angle factor (-0.000449 1/deg2)";
  parameter Real b_theta(unit="1/rad") = 1.970974815250032 "Linear coefficient of the force-angle factor (0.0344 1/deg)";
  output Real angleFactor(unit="1") "Force-angle factor 1 + a_theta*(theta* - theta)^2 + b_theta*(theta* - theta)";
equation
  for i in 1:nMax loop
    gain[i] = eta[i];
  end for;
  angleFactor = 1 + a_theta*(theta_star - theta)^2 + b_theta*(theta_star - theta);
  forceScale = A*angleFactor;
  annotation(
    __FatigueOpt(tunable={"n", "t_pulse", "eta"}, pulseCount="n", pulseTimes="t_pulse",
      pulseQuantities={"amplitudes=eta"}, objectives={"F", "CN", "A", "Km", "tau1"}),
    experiment(StartTime=0, StopTime=0.4, Tolerance=1e-10, Interval=0.001),
    Documentation(info="<html>
<p>M. S. Marion, A. S. Wexler, M. L. Hull, S. A. Binder-Macleod, <i>Predicting the effect of
muscle length on fatigue during electrical stimulation</i>, Muscle &amp; Nerve 40 (2009)
573-581, as implemented by cocofest (pyomeca/cocofest,
<code>cocofest/models/marion2009/marion2009.py</code>, class Marion2009ModelFrequency, and
<code>marion2009_with_fatigue.py</code>): Ding's force-fatigue model of an isometric
quadriceps at the knee angle theta (a parameter: the contraction is isometric).</p>
<pre>
forceScale  = A * (1 + a_theta*(theta* - theta)^2 + b_theta*(theta* - theta))      (eq. 2a)
</pre>
<p>on the equations of PartialDingPulseTrain (gain_i = eta_i, R0 = Km + r0_km). A is the
fatigue state at the reference angle theta* = 90 deg; the factor carries it to theta.
Values (cocofest's defaults, which cite the article's figure 3 unless said):
A_rest = 1473 N/s, tau1_rest = 0.04298 s, tau2 = 0.10536 s, Km_rest = 0.128, tau_c = 0.020 s,
r0_km = 1.168; fatigue: alpha_A = -0.2006 1/s2, tau_fat = 97.48 s, alpha_tau1 = 1.563e-4 1/N,
alpha_Km = 6.269e-5 1/(N.s) (cocofest writes them -2.006*10e-2, 1.563*10e-5, 6.269*10e-6:
the same numbers, as for Ding 2003 in PartialDingPulseTrain; cocofest removed the minus sign
the article prints for alpha_tau1 and alpha_Km, and so does this model); theta* = 90 deg.
a_theta = -0.000449 1/deg2 and b_theta = 0.0344 1/deg are Marion et al. 2013's (cocofest:
\"couldn't be found in 2009\"); in SI they are -0.000449*(180/pi)^2 1/rad2 and
0.0344*(180/pi) 1/rad. The factor is largest, 1.659, at theta = theta* - b/(2|a|) = 51.7 deg,
and 1 at theta*.</p>
<p>Difference from cocofest: its fatigue variant scales the state A by the factor before
its fatigue equation (dA/dt = -(A*factor - A_rest)/tau_fat + ...), so at an angle other
than 90 deg A would relax to A_rest/factor; here the fatigue state A relaxes to A_rest and
only the force scale carries the factor. The angle is bounded by 0 and 110 deg, the article's
knee angles (15-90 deg) with a margin: the factor is positive from -9.1 to 112.5 deg only. The angles are in rad
with displayUnit=\"deg\".</p>
</html>"));
end Marion2009;
