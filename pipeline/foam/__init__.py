"""The OpenFOAM case on disk: generating it, running it, reading what it sampled.

case        the case of a scene from the template: `parameters`, case.json, the plate table
foamcase    FoamCase, the case on disk: time folders, parameters, record, cells, logs, sets
sampling    the bed sampling layout (set names, offsets, bed-line depths), shared by both
runner      the solve loop: mesh, restart, one period per chunk until periodic
tools       running one OpenFOAM tool: environment, log, process group, SIGTERM
logs        the lines read from OpenFOAM's logs
mappedplate v1912 work-arounds of the bending plate's timeVaryingMappedFixedValue
bedfit      the bed pressure of a finished run: the first-harmonic fit, pressure.nc's layout
"""
