within MuscleFatigue;
package Examples "Runnable experiments: the baselines of the seed documents"
  extends MuscleFatigue.Icons.ExamplesPackage;
  annotation(Documentation(info="<html>
<p>The two baselines against which the optimal strategies are compared.</p>
</html>"));
end Examples;
