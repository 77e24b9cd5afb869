"""Coupled systems as SSP 1.0 files: SystemStructure.ssd plus the FMUs under resources/.

The systems of the library (SYSTEMS) couple the stimulation-driven muscle with a stimulator
or a closed-loop controller (and the leg of Marion 2013); each has a monolithic twin in modelica/MuscleFatigue/Examples
(the same blocks connected by equations, compiled into one FMU), which is the reference that
a co-simulation of the .ssp must reproduce (tests/test_ssp_systems.py).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from fatigue_opt.build import __version__
from fatigue_opt.build.package import write_zip

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
# OMSimulator reads the kind of system and its master from its own vendor annotation (SSP 1.0
# allows vendor annotations in ssd:Annotations); without it the import fails
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
TOLERANCE = 1e-10  # relative tolerance of the FMUs' integrators in the coupled runs
FMU_TYPE = "application/x-fmu-sharedlibrary"


@dataclass(frozen=True)
class System:
    name: str
    description: str
    components: dict[str, str]  # instance name -> model identifier (an FMU of the build)
    connections: tuple[tuple[str, str, str, str], ...]  # (from element, output, to element, input)
    stop_time: float
    monolithic: str  # identifier of the monolithic reference model
    step: float = 0.001  # communication step (s): the pulse times of the trains lie on this grid


SYSTEMS = (
    System("StimulatorMuscle", "Stimulator (optimal train of Bakir et al.) driving the stimulation-driven Ding muscle",
           {"stimulator": "Stimulator", "muscle": "DingStimulated"},
           (("stimulator", "pulse", "muscle", "pulse"), ("stimulator", "eta", "muscle", "eta")),
           0.4, "StimulatedOptimalTrain"),
    System("ControllerMuscle", "PI force controller closing the loop around the stimulation-driven Ding muscle",
           {"controller": "ForceController", "muscle": "DingStimulated"},
           (("controller", "pulse", "muscle", "pulse"), ("controller", "eta", "muscle", "eta"),
            ("muscle", "F", "controller", "F")),
           0.4, "ClosedLoopForce"),
    System("ControllerMuscleLeg", "PI force controller, Marion 2013 quadriceps and the leg it moves: the muscle's "
           "force swings the leg, the leg's angle and velocity set the muscle's force scale",
           {"controller": "ForceController", "muscle": "Marion2013Stimulated", "leg": "KneeLeg"},
           (("controller", "pulse", "muscle", "pulse"), ("controller", "eta", "muscle", "eta"),
            ("muscle", "F", "controller", "F"), ("muscle", "F", "leg", "F"),
            ("leg", "theta", "muscle", "theta"), ("leg", "omega", "muscle", "omega")),
           0.4, "ClosedLoopLeg"),
)


def interface(fmu: Path) -> dict[str, tuple[str, str]]:
    """Inputs and outputs of an FMU: name -> (causality, FMI 2 type name)."""
    with zipfile.ZipFile(fmu) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    result = {}
    for sv in root.iter("ScalarVariable"):
        if sv.get("causality") in ("input", "output"):
            kind = next(child.tag for child in sv if child.tag in ("Real", "Integer", "Boolean", "String"))
            result[sv.get("name")] = (sv.get("causality"), kind)
    return result


def system_structure(system: System, fmus: dict[str, Path]) -> str:
    """SystemStructure.ssd of `system`; `fmus` maps each component to its FMU file."""
    ET.register_namespace("ssd", SSD)
    ET.register_namespace("ssc", SSC)
    ET.register_namespace("oms", OMS)
    root = ET.Element(f"{{{SSD}}}SystemStructureDescription", {
        "version": "1.0", "name": system.name, "generationTool": f"fatigue-opt fmu_build {__version__}"})
    sys_el = ET.SubElement(root, f"{{{SSD}}}System", {"name": "root", "description": system.description})
    elements = ET.SubElement(sys_el, f"{{{SSD}}}Elements")
    for name, identifier in system.components.items():
        component = ET.SubElement(elements, f"{{{SSD}}}Component", {
            "name": name, "type": FMU_TYPE, "source": f"resources/{identifier}.fmu"})
        connectors = ET.SubElement(component, f"{{{SSD}}}Connectors")
        for variable, (causality, kind) in interface(fmus[name]).items():
            connector = ET.SubElement(connectors, f"{{{SSD}}}Connector", {"name": variable, "kind": causality})
            ET.SubElement(connector, f"{{{SSC}}}{kind}")
    connections = ET.SubElement(sys_el, f"{{{SSD}}}Connections")
    for start, output, end, input_ in system.connections:
        ET.SubElement(connections, f"{{{SSD}}}Connection", {
            "startElement": start, "startConnector": output, "endElement": end, "endConnector": input_})
    information = _oms_annotation(sys_el, {})
    ET.SubElement(information, f"{{{OMS}}}FixedStepMaster", {
        "description": "oms-ma", "stepSize": repr(system.step), "relativeTolerance": repr(TOLERANCE)})
    experiment = ET.SubElement(root, f"{{{SSD}}}DefaultExperiment", {"startTime": "0.0",
                                                                     "stopTime": repr(system.stop_time)})
    # without it OMSimulator warns of "wrong/deprecated content"
    _oms_annotation(experiment, {"resultFile": "", "loggingInterval": "0.0", "bufferSize": "10"})
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _oms_annotation(parent: ET.Element, attributes: dict) -> ET.Element:
    """OMSimulator's SimulationInformation inside parent's ssd:Annotations."""
    annotation = ET.SubElement(ET.SubElement(parent, f"{{{SSD}}}Annotations"), f"{{{SSC}}}Annotation",
                               {"type": "org.openmodelica"})
    return ET.SubElement(ET.SubElement(annotation, f"{{{OMS}}}Annotations"), f"{{{OMS}}}SimulationInformation",
                         attributes)


def write_ssp(system: System, fmu_dir: Path, out_dir: Path, version: int = 2) -> Path:
    """`out_dir`/<name>.ssp from the FMI `version` FMUs in `fmu_dir` (deterministic zip)."""
    fmus = {name: Path(fmu_dir) / f"fmi{version}" / f"{identifier}.fmu" for name, identifier in system.components.items()}
    for name, path in fmus.items():
        if not path.is_file():
            raise FileNotFoundError(f"{path}: the FMU of component {name} is not built (run fatigue-opt build)")
    files = {"SystemStructure.ssd": system_structure(system, fmus).encode()}
    for name, identifier in system.components.items():
        files[f"resources/{identifier}.fmu"] = fmus[name].read_bytes()
    path = Path(out_dir) / f"{system.name}.ssp"
    write_zip(path, files)
    return path


def write_all(fmu_dir: Path, out_dir: Path) -> list[Path]:
    return [write_ssp(system, fmu_dir, out_dir) for system in SYSTEMS]
