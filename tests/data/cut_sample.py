"""Cut the committed OpenFOAM sample out of a finished plate-bed run (run by hand, not by pytest).

    .venv/bin/python tests/data/cut_sample.py /tmp/foamproto/c1 tests/data/square-15hz-c1

Keeps the last two periods of the bed sampling at every 4th time step (T/15), every 5th point of
each set (x spacing 2.5 mm, so the plate edge x = W is a sample point), the case's `parameters`,
the prototype's full-resolution harmonic fit `harmonic_bedSurface.txt`, the header of
`constant/polyMesh/owner` (it carries nCells) and the tail of `log.pimpleFoam` (its wall time).
Lines are copied verbatim: the files are OpenFOAM's own output, thinned, never rewritten.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from pipeline.foam.foamcase import FoamCase
from pipeline.foam.sampling import SAMPLE_DIR

STEPS_PER_PERIOD = 60
KEEP_PERIODS = 2
EVERY_STEP = 4
EVERY_POINT = 5


def main(source: Path, target: Path) -> None:
    folders = [folder.path for folder in FoamCase(source).sample_times()]
    # Time folders are steps 1..N (no folder at t = 0); keep whole periods counted from the end.
    last = folders[-KEEP_PERIODS * STEPS_PER_PERIOD :]
    kept = [d for i, d in enumerate(last, start=1) if i % EVERY_STEP == 0]
    if target.exists():
        shutil.rmtree(target)
    for d in kept:
        out = target / SAMPLE_DIR / d.name
        out.mkdir(parents=True)
        for f in sorted(d.glob("*_p.xy")):
            lines = f.read_text().splitlines(keepends=True)
            (out / f.name).write_text("".join(lines[::EVERY_POINT]))
    shutil.copy(source / "parameters", target / "parameters")
    shutil.copy(source / "harmonic_bedSurface.txt", target / "harmonic_bedSurface.txt")
    owner = (source / "constant" / "polyMesh" / "owner").read_text().splitlines(keepends=True)
    header = owner[: next(i for i, s in enumerate(owner) if s.startswith("// *")) + 1]
    (target / "constant" / "polyMesh").mkdir(parents=True)
    (target / "constant" / "polyMesh" / "owner").write_text("".join(header))
    log = (source / "log.pimpleFoam").read_text().splitlines(keepends=True)
    (target / "log.pimpleFoam").write_text("".join(log[-6:]))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
