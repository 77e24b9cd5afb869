within MuscleFatigue;
partial model PartialDingStimulated "Ding et al. force-fatigue dynamics driven by a stimulation signal: the equations the stimulation-driven Ding family shares"
  input Boolean pulse(start=false) "Stimulation signal: a pulse fires on each rising edge";
  input Real eta(unit="1", min=0, max=1, start=1) "Amplitude of the pulse, sampled at its rising edge";
  parameter Types.Time tau_c(min=0) = 0.020 "Time constant of the Ca2+ transient and of the tetanic enhancement";
  parameter Real R0(unit="1", min=0) = 1.143 "Enhancement of CN by a closely following pulse, when constant (R0_coupled = 0)";
  parameter Real A_rest(unit="N/s", min=0) = 3009 "Scaling factor A of the force at rest";
  parameter Real Km_rest(unit="1", min=0) = 0.103 "Sensitivity Km of strongly bound cross-bridges to CN at rest";
  parameter Types.Time tau1_rest(min=0) = 0.050957 "Force decline time constant tau1 at rest, without strongly bound cross-bridges";
  parameter Types.Time tau2(min=0) = 0.1244 "Force decline time constant with strongly bound cross-bridges";
  parameter Types.Time tau_fat(displayUnit="s", min=0) = 127 "Recovery time constant of the fatigue states A, Km, tau1";
  parameter Real alpha_A(unit="1/s2") = -0.4 "Coefficient of the force in the fatigue of A";
  parameter Real alpha_Km(unit="1/(N.s)") = 1.9e-5 "Coefficient of the force in the fatigue of Km";
  parameter Real alpha_tau1(unit="1/N") = 2.1e-5 "Coefficient of the force in the fatigue of tau1";
  parameter Integer R0_coupled(min=0, max=1) = 0 "0: the constant R0; 1: R0 = Km + r0_km with the fatigue state Km (Ding et al. 2003, cocofest)";
  parameter Real r0_km(unit="1") = 1.04 "R0 - Km when R0 follows Km (R0_coupled = 1)";
  output Types.Rate Es "Stimulation signal driving CN";
  output Real CN(unit="1", start=0, fixed=true) "Normalized concentration of the Ca2+-troponin complex";
  output Types.Force F(start=0, fixed=true, nominal=100) "Force";
  output Real A(unit="N/s", start=A_rest, fixed=true, nominal=3000) "Scaling factor of the force (fatigue state)";
  output Real Km(unit="1", start=Km_rest, fixed=true, nominal=0.1) "Sensitivity of strongly bound cross-bridges to CN (fatigue state)";
  output Types.Time tau1(start=tau1_rest, fixed=true, nominal=0.05) "Force decline time constant without strongly bound cross-bridges (fatigue state)";
  output Integer pulses(start=0) "Number of pulses fired so far";
protected
  Real gain(unit="1") "Factor of the contribution of a pulse fired now (eta, times a recruitment factor where a model has one); sampled at the edge";
  Real pulseForceFactor(unit="1") "Factor of the force scale set by a pulse fired now (1, or a factor of its width); sampled at the edge";
  discrete Real forceFactor(unit="1", start=1) "Factor of the force scale set by the last pulse fired";
  discrete Real S(unit="1", start=0) "Sum of gain_i*exp(-(t_last - t_i)/tau_c) over the pulses fired, at the last pulse";
  discrete Real SR(unit="1", start=0) "Sum of gain_i*d_i*exp(-(t_last - t_i)/tau_c), d_i = exp(-(t_i - t_{i-1})/tau_c) (d_1 = 0), at the last pulse";
  discrete Types.Time t_last(start=0) "Time of the last pulse";
  Real R0eff(unit="1") "R0 in use: constant, or Km + r0_km";
  Real beta(unit="1") "Hill factor CN/(Km + CN)";
  Real forceScale(unit="N/s") "Force scale of the force equation: A*forceFactor, with a model's angle and velocity terms where it has them";
equation
  // a pulse high from the start fires at initialization (initial() and pulse), later ones on their edge
  when edge(pulse) or initial() and pulse then
    S = pre(S)*exp(-(time - pre(t_last))/tau_c) + gain;
    SR = pre(SR)*exp(-(time - pre(t_last))/tau_c)
      + (if pre(pulses) == 0 then 0 else gain*exp(-(time - pre(t_last))/tau_c));
    forceFactor = pulseForceFactor;
    t_last = time;
    pulses = pre(pulses) + 1;
  end when;
  R0eff = R0 + R0_coupled*(Km + r0_km - R0);
  Es = (S + (R0eff - 1)*SR)*exp(-(time - t_last)/tau_c)/tau_c;
  beta = CN/(Km + CN);
  der(CN) = Es - CN/tau_c;
  der(F) = forceScale*beta - F/(tau1 + tau2*beta);
  der(A) = -(A - A_rest)/tau_fat + alpha_A*F;
  der(Km) = -(Km - Km_rest)/tau_fat + alpha_Km*F;
  der(tau1) = -(tau1 - tau1_rest)/tau_fat + alpha_tau1*F;
  annotation(Documentation(info="<html>
<p>The equations of PartialDingPulseTrain with the pulse train as a signal: each rising
edge of the Boolean input <code>pulse</code> fires a pulse whose factor <code>gain</code>
(eta, times a model's recruitment factor) is sampled at that edge. The sum over the past
pulses is kept in two discrete states, so one evaluation costs one exponential whatever the
number of pulses. With R_i = 1 + (R0 - 1)*d_i, d_i = exp(-(t_i - t_{i-1})/tau_c), d_1 = 0:</p>
<pre>
at a pulse (time t_i):  S  = pre(S)*exp(-(t_i - t_{i-1})/tau_c) + gain_i
                        SR = pre(SR)*exp(-(t_i - t_{i-1})/tau_c) + gain_i*d_i,   t_last = t_i
between pulses:         Es = (S + (R0 - 1)*SR)*exp(-(t - t_last)/tau_c)/tau_c
</pre>
<p>which equals the sum of PartialDingPulseTrain, also when R0 = Km + r0_km follows the
fatigue state Km(t) (R0_coupled = 1): R0 enters linearly, so the two sums separate.
The force scale is A times <code>forceFactor</code>, the factor of the last pulse fired
(its width factor in Ding2007Stimulated, 1 otherwise), and in Marion2013Stimulated also the
leg's angle factor and velocity term. Each model says what <code>gain</code>,
<code>pulseForceFactor</code> and <code>forceScale</code> are. (The when-equation sampling them
stays here: the compiler lowers a when-equation in the class that declares its variables.)</p>
</html>"));
end PartialDingStimulated;
