"""Run by ParaView's pvbatch, not by pytest (tests/test_clients.py starts it): open each XDMF
file named on the command line as ParaView's File > Open does, read it at every time step
and print what the reader gave, one line `surface <JSON>` a file. Each file is read in a
process forked for it (ParaView started once), so one that makes the reader abort is
reported as that, `{"path": ..., "signal": N}`, and the files after it are still read.

    pvbatch --force-offscreen-rendering tests/paraview_surfaces.py heap.xdmf ...
"""

import json
import os
import sys

from paraview.simple import OpenDataFile
from vtkmodules.util.numpy_support import vtk_to_numpy


def read(path):
    reader = OpenDataFile(path)
    if reader is None:
        return {"path": path, "reader": None}
    times = [float(t) for t in reader.TimestepValues]
    algorithm = reader.GetClientSideObject()  # pvbatch runs the pipeline in this process
    steps = []
    for t in times:
        algorithm.UpdateTimeStep(t)
        data = algorithm.GetOutputDataObject(0)
        arrays = data.GetPointData()
        steps.append(
            {
                "points": data.GetNumberOfPoints(),
                "cells": data.GetNumberOfCells(),
                "arrays": [arrays.GetArrayName(i) for i in range(arrays.GetNumberOfArrays())],
                "h": vtk_to_numpy(arrays.GetArray("h")).tolist() if arrays.HasArray("h") else None,
                "xyz": vtk_to_numpy(data.GetPoints().GetData()).tolist(),
            }
        )
    return {"path": path, "reader": reader.GetXMLName(), "times": times, "steps": steps}


for path in sys.argv[1:]:
    child = os.fork()
    if child == 0:
        print("surface " + json.dumps(read(path)), flush=True)
        os._exit(0)
    _, status = os.waitpid(child, 0)
    if os.WIFSIGNALED(status) or os.WEXITSTATUS(status) != 0:
        failed = {"path": path, "signal": os.WTERMSIG(status) if os.WIFSIGNALED(status) else 0}
        print("surface " + json.dumps(failed | {"exit": os.WEXITSTATUS(status)}), flush=True)
