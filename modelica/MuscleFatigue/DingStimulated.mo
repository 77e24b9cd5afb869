within MuscleFatigue;
model DingStimulated "Ding et al. (2003) force-fatigue model driven by a stimulation signal: a pulse fires on each rising edge of the input pulse"
  extends PartialDingStimulated;
equation
  gain = eta;
  pulseForceFactor = 1;
  forceScale = A*forceFactor;
  annotation(
    __FatigueOpt(objectives={"F", "CN", "A", "Km", "tau1"}),
    Documentation(info="<html>
<p>The model of <code>DingForceFatigue</code> with the pulse train as a signal instead of
parameters, for co-simulation with a stimulator or a closed-loop controller: each rising
edge of the Boolean input <code>pulse</code> fires a pulse of amplitude <code>eta</code>
(sampled at that edge). The equations are those of PartialDingStimulated with gain = eta
and pulseForceFactor = 1 (the sum over the past pulses in discrete states, one exponential per
evaluation), which equal the sum of <code>DingForceFatigue</code>. In Co-Simulation a pulse fires
at the communication point where <code>pulse</code> rises (put the pulse times on
communication points); in Model Exchange at the event where the importer changes the
input. The variants of the other pulse models (Ding2007Stimulated, Hmed2018Stimulated) extend
the same partial and sample the pulse's quantity (width, intensity) at the edge.</p>
</html>"));
end DingStimulated;
