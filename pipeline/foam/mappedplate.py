"""Work-arounds of v1912's timeVaryingMappedFixedValue point patch, the bending plate's motion.

* The patch reads its `value` entry twice (the base class and its own constructor); a
  nonuniform value is a compound token that can be taken only once, so every tool reading a
  written pointDisplacement of a bending plate (pimpleFoam on restart, decomposePar,
  reconstructPar) dies with "compound has already been transferred". Without `value` the patch
  evaluates its table at the time read, which is the same value: `drop_mapped_plate_values`.
* It opens `Time::caseConstant()/boundaryData` relative to the working directory, not the
  case: "../constant" for a processor case. `tool_cwd` says where such tools must run.

The edit is made on the bytes of the written file, so that nothing else in it changes (a
dictionary parser would rewrite the whole field).
"""

from __future__ import annotations

import re
from pathlib import Path

from pipeline.archive import replacing
from pipeline.foam.foamcase import FoamCase
from pipeline.scene import Scene

PLATE_BLOCK = re.compile(rb"\n(\s*)plate\s*\{[^}]*\}")
MAPPED_VALUE = re.compile(rb"\n\s*value\s+nonuniform[^;]*;")
MAPPED_TYPE = b"timeVaryingMappedFixedValue"


def tool_cwd(case_dir: Path, scene: Scene) -> Path | None:
    """Where processor-case tools (pimpleFoam -parallel, reconstructPar) must run.

    Run from `<case>/system` (with -case), "../constant" is `<case>/constant`. None: the case
    root.
    """
    return Path(case_dir) / "system" if scene.plate.kind == "flexible" else None


def drop_mapped_plate_values(case_dir: Path) -> int:
    """Remove the plate's nonuniform `value` from every written `pointDisplacement` (root and
    processor*) whose plate patch is timeVaryingMappedFixedValue; returns the files changed."""
    case = FoamCase(case_dir)
    changed = 0
    for root in (case, *case.processors()):
        for folder in root.times():
            changed += _drop_value(folder.path / "pointDisplacement")
    return changed


def _drop_value(path: Path) -> int:
    """1 if the plate's mapped `value` was removed from `path`, else 0."""
    if not path.is_file():
        return 0
    data = path.read_bytes()
    block = PLATE_BLOCK.search(data)
    if block is None or MAPPED_TYPE not in block.group(0):
        return 0
    fixed = MAPPED_VALUE.sub(b"", block.group(0))
    if fixed == block.group(0):
        return 0
    with replacing(path) as tmp:
        tmp.write_bytes(data[: block.start()] + fixed + data[block.end() :])
    return 1
