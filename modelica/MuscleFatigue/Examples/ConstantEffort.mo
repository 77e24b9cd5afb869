within MuscleFatigue.Examples;
model ConstantEffort "Thesis baseline without a strategy: constant brain effort B = 10 1/s for 30 s"
  extends MuscleFatigue.Icons.Example;
  parameter Real B0(unit="1/s") = 10 "Constant brain effort";
  MuscleFatigue.ThreeCompartment muscle "Three-compartment muscle";
equation
  muscle.B = B0;
  annotation(
    experiment(StartTime=0, StopTime=30, Tolerance=1e-10, Interval=0.06),
    Documentation(info="<html>
<p>The 'no optimal strategy' row of Chiu (2023), Table 4-1: a = 2286.3 %&middot;s,
b = 703.65 %&middot;s, c = 300 (trapezoidal rule).</p>
</html>"));
end ConstantEffort;
