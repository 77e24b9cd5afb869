within MuscleFatigue.Examples;
model ClosedLoopLeg "PI force controller, Marion 2013 muscle and the leg it moves: the monolithic reference of the coupled leg"
  extends MuscleFatigue.Icons.Example;
  input Types.Force F_load(start=0) "External load at the ankle, as a force at the muscle's moment arm";
  MuscleFatigue.ForceController controller "40 Hz pulses, amplitude from the force error";
  MuscleFatigue.Marion2013Stimulated muscle "Quadriceps driven by the controller, at the leg's angle and velocity";
  MuscleFatigue.KneeLeg leg "Shank moved by the muscle's force";
equation
  muscle.pulse = controller.pulse;
  muscle.eta = controller.eta;
  controller.F = muscle.F;
  leg.F = muscle.F;
  leg.F_load = F_load;
  muscle.theta = leg.theta;
  muscle.omega = leg.omega;
  annotation(
    experiment(StartTime=0, StopTime=0.4, Tolerance=1e-10, Interval=0.001),
    Documentation(info="<html>
<p>The system of the SSP file <code>ControllerMuscleLeg.ssp</code> as one model.</p>
</html>"));
end ClosedLoopLeg;
