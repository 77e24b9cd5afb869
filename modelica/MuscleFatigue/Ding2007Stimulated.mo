within MuscleFatigue;
model Ding2007Stimulated "Ding et al. (2007) force-fatigue model driven by a stimulation signal: a pulse of width pd fires on each rising edge of the input pulse"
  extends PartialDingStimulated(tau_c=0.011, R0_coupled=1, A_rest=a_scale, Km_rest=0.137, tau1_rest=0.060601, tau2=0.001);
  input Types.Time pd(min=0, max=0.0006, start=0.0003) "Width of the pulse, sampled at its rising edge";
  parameter Real a_scale(unit="N/s", min=0) = 4920 "Force scale A at rest, reached by long pulses";
  parameter Types.Time pd0(min=0) = 0.000131405 "Pulse width below which a pulse produces no force (offset of the width factor)";
  parameter Types.Time pdt(min=0) = 0.000194138 "Width constant of the saturating width factor";
  output Real widthFactor(unit="1") "Factor 1 - exp(-(pd - pd0)/pdt) of the width of the last pulse that fired";
equation
  gain = eta;
  pulseForceFactor = 1 - exp(-(pd - pd0)/pdt);
  forceScale = A*forceFactor;
  widthFactor = forceFactor;
  annotation(
    __FatigueOpt(objectives={"F", "CN", "A", "Km", "tau1"}),
    Documentation(info="<html>
<p>The model of <code>Ding2007</code> with the pulse train as a signal: each rising edge of
the Boolean input <code>pulse</code> fires a pulse of amplitude <code>eta</code> and width
<code>pd</code>, both sampled at that edge. The equations are those of
PartialDingStimulated with gain = eta and the force scale A*(1 - exp(-(pd_last - pd0)/pdt)),
pd_last the width of the last pulse fired (pulseForceFactor sampled at the edge), and the parameters of Ding2007 (see there).</p>
</html>"));
end Ding2007Stimulated;
