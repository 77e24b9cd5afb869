"""Modelica -> FMU compiler: pymoca (parse, flatten) -> CasADi (explicit form, C code)
-> a hand-written FMI 2.0 / 3.0 runtime with an embedded integrator -> cc -> .fmu."""

__version__ = "0.1.0"
