within MuscleFatigue;
package Icons "Icons of the library's classes (as Modelica.Icons, which is not available here)"
  partial model Example "Icon of a runnable example"
    annotation(Icon(coordinateSystem(extent={{-100, -100}, {100, 100}}), graphics={
      Ellipse(lineColor={75, 138, 73}, fillColor={255, 255, 255}, fillPattern=FillPattern.Solid,
        extent={{-100, -100}, {100, 100}}),
      Polygon(lineColor={0, 0, 255}, fillColor={75, 138, 73}, pattern=LinePattern.None,
        fillPattern=FillPattern.Solid, points={{-36, 60}, {64, 0}, {-36, -60}, {-36, 60}})}));
  end Example;
  partial package ExamplesPackage "Icon of a package of runnable examples"
    annotation(Icon(coordinateSystem(extent={{-100, -100}, {100, 100}}), graphics={
      Rectangle(lineColor={200, 200, 200}, fillColor={248, 248, 248}, fillPattern=FillPattern.HorizontalCylinder,
        extent={{-100, -100}, {100, 100}}, radius=25),
      Polygon(origin={8, 14}, lineColor={78, 138, 73}, fillColor={78, 138, 73}, pattern=LinePattern.None,
        fillPattern=FillPattern.Solid, points={{-58, 46}, {42, -14}, {-58, -74}, {-58, 46}})}));
  end ExamplesPackage;
end Icons;
