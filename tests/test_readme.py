"""The README's Python examples run as written (in a temporary directory, on the FMUs of the
test session), and the scripting loop over weights gives the J that `fatigue-opt solve` gives
for the same problem written as a file."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fatigue_opt import paths
from reference_models import BAKIR_TRAIN, ding

ROOT = Path(__file__).resolve().parents[1]


def python_blocks(section: str | None = None) -> list[str]:
    """The ```python blocks of README.md (of one "## " section, if given), in order."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    if section is not None:
        text = re.search(rf"^## {re.escape(section)}\n(.*?)(?=^## |\Z)", text, re.M | re.S).group(1)
    return re.findall(r"^```python\n(.*?)^```", text, re.M | re.S)


@pytest.fixture
def in_scratch(tmp_path, fmu_dir, monkeypatch):
    """A temporary working directory whose build/fmus are the session's FMUs, also found by
    fatigue_opt through $FATIGUE_OPT_FMUS; matplotlib draws without a display."""
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "fmus").symlink_to(fmu_dir)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("FATIGUE_OPT_FMUS", str(fmu_dir))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    import matplotlib
    matplotlib.use("Agg")
    return tmp_path


def run_blocks(blocks: list[str], name: str) -> dict:
    namespace: dict = {"__name__": name}
    for k, block in enumerate(blocks):
        exec(compile(block, f"README.md ({name} block {k + 1})", "exec"), namespace)
    return namespace


def test_the_scripting_example_gives_the_j_of_the_command_line(in_scratch, fmu_dir, capsys):
    blocks = python_blocks("Scripting")
    assert len(blocks) >= 2 and "for w in" in blocks[0]
    namespace = run_blocks(blocks, "scripting")
    namespace["plt"].close("all")
    printed = capsys.readouterr().out
    results = namespace["results"]
    assert sorted(results) == [0.5, 1.0, 2.0]
    assert (in_scratch / "out" / "effort.png").stat().st_size > 10_000
    assert "F(0.4 s) = 292.57 N" in printed and "cancelled 5" in printed

    seed = (paths.PROBLEMS / "j1.toml").read_text()
    for w, result in results.items():
        assert (result.status, result.verdict) == ("converged", "holds")
        assert f"wB = {w}: J = {result.objective:.6f}" in printed
        # the same problem as a file, solved by the command line
        text = seed.replace("weights = { MA = 1.0, MF = 0.0, B2 = 1.0 }", f"weights = {{ MA = 1.0, MF = 0.0, B2 = {w} }}")
        assert text != seed or w == 1.0
        problem_file = in_scratch / f"j1_wB{w}.toml"
        problem_file.write_text(text)
        done = subprocess.run([sys.executable, "-m", "fatigue_opt.cli", "--fmu-dir", str(fmu_dir), "solve",
                               str(problem_file), "--out", str(in_scratch / f"cli_{w}")],
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        cli = json.loads((in_scratch / f"cli_{w}" / "result.json").read_text())
        assert result.objective == pytest.approx(cli["objective"], rel=1e-12, abs=0)
        assert cli["certificate"]["verdict"] == "holds"
    # more weight on the effort cost: less effort and a lower J (J1 is B2 = 1)
    assert results[0.5].objective > results[1.0].objective > results[2.0].objective
    assert results[0.5].metrics["c"] > results[1.0].metrics["c"] > results[2.0].metrics["c"]


COUPLING = "Stimulation as a signal and coupled systems"


def test_every_python_example_of_the_readme_runs(in_scratch, capsys):
    blocks = python_blocks()
    own_tests = python_blocks("Scripting") + python_blocks(COUPLING)
    others = [b for b in blocks if b not in own_tests]
    assert others, "the README's other Python examples (fmpy) are no longer found"
    run_blocks(others, "others")
    # the fmpy example prints F(0.4 s) in N with the last pulse moved to 0.36 s
    train = [*BAKIR_TRAIN[:-1], 0.36]
    reference = ding(train, [1.0] * 8, 0.4, np.array([0.4]))[0, 1]
    assert float(capsys.readouterr().out.split()[-1]) == pytest.approx(reference, rel=1e-6)


def test_the_coupling_example_runs_the_stimulator_and_the_muscle(in_scratch, fmu_dir, capsys):
    """The fmpy master example of the coupling section, on the SSP files `fatigue-opt build --ssp`
    writes: F(0.4 s) of the stimulator's default train (the indirect optimum of Bakir et al.)
    against the scipy reference of the parameter-train model (1e-6: the train lies on the 1 ms
    communication grid, so the coupled run loses nothing)."""
    from fatigue_opt.build.ssp import SYSTEMS, write_ssp
    from fatigue_opt.studies.published import BAKIR_TRAINS

    for system in SYSTEMS:
        write_ssp(system, fmu_dir, fmu_dir / "ssp")
    blocks = python_blocks(COUPLING)
    assert blocks, "the coupling section's Python example is no longer found"
    run_blocks(blocks, "coupling")
    printed = capsys.readouterr().out
    times = BAKIR_TRAINS["indirect"][0]
    reference = ding(times, [1.0] * len(times), 0.4, np.array([0.4]))[0, 1]
    assert float(printed.split()[0]) == pytest.approx(reference, rel=1e-6)
    # the leg example: the coupled run within the step-halving bound of test_ssp_systems
    leg = {" ".join(line.split()[:-2]): [float(x) for x in line.split()[-2:]]
           for line in printed.splitlines() if line.startswith("leg ")}
    mono, coarse, fine = leg["leg monolithic"], leg["leg 0.001"], leg["leg 0.0005"]
    for m, c, f in zip(mono, coarse, fine):
        assert 1.7 <= (c - m) / (f - m) <= 2.3 and abs(c - m) <= 1.7 / 0.7 * abs(c - f)
