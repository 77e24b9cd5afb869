"""Build every model of a Modelica package into FMI 2.0 and FMI 3.0 FMUs."""
from __future__ import annotations

import hashlib
import html
import json
import os
import tempfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

from typing import TYPE_CHECKING

from fatigue_opt.build import __version__

if TYPE_CHECKING:
    from fatigue_opt.build.explicit import ExplicitModel
    from fatigue_opt.build.layout import Layout

# The compiler (pymoca, CasADi, scipy.sparse: about 0.6 s of imports) is imported where a build
# happens: every `fatigue-opt solve` asks build_package whether the FMUs are up to date.

VERSIONS = (2, 3)
_TOKEN_PLACEHOLDER = "@INSTANTIATION_TOKEN@"


@dataclass
class BuiltFmu:
    model: str  # full Modelica name
    identifier: str
    version: int
    path: Path


def fmu_path(out_dir: Path, identifier: str, version: int) -> Path:
    return Path(out_dir) / f"fmi{version}" / f"{identifier}.fmu"


def identifiers(names: list[str]) -> dict[str, str]:
    """Short model identifiers (ThreeCompartment), the full dotted name where they would clash."""
    short = [n.split(".")[-1] for n in names]
    return {n: (s if short.count(s) == 1 else n.replace(".", "_")) for n, s in zip(names, short)}


def build_date() -> str:
    """generationDateAndTime: $SOURCE_DATE_EPOCH if set (reproducible-builds.org), else none.

    Builds of the same sources must be byte-identical: `fatigue-opt check` recognizes the
    project's FMUs by SHA-256, and a clock in modelDescription.xml would make every rebuild a
    stranger. The attribute is optional in FMI 2.0 and 3.0."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if not epoch:
        return ""
    return datetime.fromtimestamp(int(epoch), timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def build_fmu(model: ExplicitModel, identifier: str, version: int, out_dir: Path) -> BuiltFmu:
    from fatigue_opt.build.codegen import write_sources
    from fatigue_opt.build.layout import instantiation_token, make_layout
    from fatigue_opt.build.model_description import (default_tolerance, fmi2_model_description,
                                                     fmi3_build_description, fmi3_model_description)
    from fatigue_opt.build.package import compile_library, platform_directory, write_zip

    layout = make_layout(model, identifier)
    tolerance = default_tolerance(layout)
    date = build_date()
    with tempfile.TemporaryDirectory(prefix="fmu_build_") as tmp:
        sources_dir = Path(tmp) / "sources"
        sources = write_sources(layout, _TOKEN_PLACEHOLDER, tolerance, version, sources_dir)
        describe = (lambda t, d: fmi2_model_description(layout, t, d, sources)) if version == 2 else \
            (lambda t, d: fmi3_model_description(layout, t, d))
        digest = hashlib.sha256(describe(_TOKEN_PLACEHOLDER, "").encode())
        for name in sources:
            digest.update((sources_dir / name).read_bytes())
        token = instantiation_token(digest.hexdigest())
        table = sources_dir / "model.c"
        table.write_text(table.read_text().replace(_TOKEN_PLACEHOLDER, token))
        library = Path(tmp) / f"{identifier}.so"
        compile_library(sources_dir, sources, library)
        files = {f"sources/{n}": (sources_dir / n).read_bytes() for n in sources}
        files[f"binaries/{platform_directory(version)}/{identifier}.so"] = library.read_bytes()
    files["modelDescription.xml"] = describe(token, date).encode()
    files["documentation/index.html"] = documentation(layout).encode()
    if version == 3:
        files["sources/buildDescription.xml"] = fmi3_build_description(layout, sources).encode()
    path = fmu_path(out_dir, identifier, version)
    write_zip(path, files)
    return BuiltFmu(model.flat.name, identifier, version, path)


def documentation(layout: Layout) -> str:
    flat = layout.model.flat
    rows = "\n".join(
        f"<tr><td>{html.escape(v.name)}</td><td>{v.causality}</td><td>{html.escape(v.unit or '')}</td>"
        f"<td>{'' if v.start is None else v.start}</td><td>{html.escape(v.description)}</td></tr>"
        for v in layout.variables if v.kind != "derivative")
    return (f"<html><head><meta charset='utf-8'><title>{html.escape(flat.name)}</title></head><body>\n"
            f"<h1>{html.escape(flat.name)}</h1>\n<p>{html.escape(flat.description)}</p>\n"
            f"{_inner_html(flat.documentation)}\n"
            "<h2>Variables</h2>\n<table border='1'><tr><th>name</th><th>causality</th><th>unit</th>"
            f"<th>start</th><th>description</th></tr>\n{rows}\n</table>\n"
            f"<p>Built by fmu_build {__version__} from the Modelica source.</p></body></html>\n")


def _inner_html(text: str) -> str:
    return text.replace("<html>", "").replace("</html>", "").strip()


def source_digest(modelica_dir: Path) -> str:
    """What a build depends on: the Modelica sources and the compiler itself."""
    digest = hashlib.sha256(__version__.encode())
    roots = [Path(modelica_dir), Path(__file__).parent]
    for root in roots:
        for path in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in (".mo", ".order", ".py", ".c", ".h")):
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def build_package(modelica_dir: Path, out_dir: Path, progress: Callable[[str], None] = lambda s: None,
                  force: bool = False) -> list[BuiltFmu]:
    """Build all models of the package in `modelica_dir` into `out_dir`/fmi2 and fmi3.

    A stamp with the sources' digest lets an unchanged package skip the build (and the parse)."""
    out_dir = Path(out_dir)
    stamp = out_dir / ".source-digest.json"
    digest = source_digest(Path(modelica_dir))
    if not force and stamp.is_file():
        try:
            recorded = json.loads(stamp.read_text())
            previous = [BuiltFmu(b["model"], b["identifier"], b["version"], out_dir / b["path"])
                        for b in recorded["fmus"]]
        except (ValueError, KeyError, TypeError):
            recorded, previous = {}, []
        if recorded.get("digest") == digest and previous and all(b.path.is_file() for b in previous):
            progress(f"FMUs up to date in {out_dir}")
            return previous
    from fatigue_opt.build.explicit import make_explicit
    from fatigue_opt.build.frontend import flatten_model, load_package
    from fatigue_opt.build.package import compiler

    compiler()  # no C compiler: say so in one line before the parse, not after it
    package = load_package(Path(modelica_dir))
    ids = identifiers(package.models)
    built = []
    for name in package.models:
        model = make_explicit(flatten_model(package, name))
        for version in VERSIONS:
            built.append(build_fmu(model, ids[name], version, out_dir))
            progress(f"built {built[-1].path} ({name}, FMI {version}.0)")
    stamp.parent.mkdir(parents=True, exist_ok=True)
    stamp.write_text(json.dumps({"digest": digest, "fmus": [
        {"model": b.model, "identifier": b.identifier, "version": b.version,
         "path": str(b.path.relative_to(out_dir))} for b in built]}, indent=1))
    return built
