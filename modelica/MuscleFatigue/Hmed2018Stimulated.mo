within MuscleFatigue;
model Hmed2018Stimulated "Ben Hmed et al. (2018) force-fatigue model driven by a stimulation signal: a pulse of the input intensity fires on each rising edge of the input pulse"
  extends PartialDingStimulated(R0_coupled=1, tau2=0.060);
  input Real intensity(unit="mA", min=0, max=130, start=50) "Intensity of the pulse, sampled at its rising edge";
  parameter Real ar(unit="1") = 0.586 "Scale of the recruitment factor";
  parameter Real bs(unit="1/mA", min=0) = 0.026 "Steepness of fibre recruitment with the intensity";
  parameter Real Is(unit="mA") = 63.1 "Intensity of half recruitment (saturation intensity)";
  parameter Real cr(unit="1") = 0.833 "Offset of the recruitment factor";
  output Real lambda(unit="1") "Recruitment factor lambda(I) = ar*(tanh(bs*(I - Is)) + cr) of the input intensity";
equation
  lambda = ar*(tanh(bs*(intensity - Is)) + cr);
  gain = eta*lambda;
  pulseForceFactor = 1;
  forceScale = A*forceFactor;
  annotation(
    __FatigueOpt(objectives={"F", "CN", "A", "Km", "tau1"}),
    Documentation(info="<html>
<p>The model of <code>Hmed2018</code> with the pulse train as a signal: each rising edge of
the Boolean input <code>pulse</code> fires a pulse of amplitude <code>eta</code> and
intensity <code>intensity</code> (mA), both sampled at that edge. The equations are those of
PartialDingStimulated with gain = eta*lambda(I), pulseForceFactor = 1, and the parameters of
Hmed2018 (see there).</p>
</html>"));
end Hmed2018Stimulated;
