"""The commands a sweep's Snakemake jobs run (not for people; `heapfoam sweep` writes them):

python -m pipeline.sweep point SWEEP_DIR POINT     one point -> points/<point>/status.json
python -m pipeline.sweep collect SWEEP_DIR         sweep.nc and its figures
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.sweep.collect import collect
from pipeline.sweep.point import run_point


def main(argv: list[str]) -> int:
    if len(argv) == 3 and argv[0] == "point":
        status = run_point(Path(argv[1]), argv[2])
        print(f"{status['point']}: {status['status']} {status['reason']}".rstrip())
        return 0
    if len(argv) == 2 and argv[0] == "collect":
        print(collect(Path(argv[1])))
        return 0
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
