within MuscleFatigue.Examples;
model BakirInitialTrain "Bakir et al. initial train: 8 pulses at 0, 50, 100, 150, 200, 300, 350, 380 ms over 0.4 s"
  extends MuscleFatigue.Icons.Example;
  MuscleFatigue.DingForceFatigue muscle(n = 8) "Stimulated muscle, default pulse train";
  annotation(
    experiment(StartTime=0, StopTime=0.4, Tolerance=1e-10, Interval=0.001),
    Documentation(info="<html>
<p>The starting train of Bakir et al. (2020), Table 1, with all amplitudes 1. The force
at the end of the train is F(0.4 s) = 292.57 N.</p>
</html>"));
end BakirInitialTrain;
