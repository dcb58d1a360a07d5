"""The run core: one co-simulation run, the controller FMU and the occupant plant in lockstep.

Owns a scenario (`scenario`, its pulse `pulse`, its FMU parameters `parameters`, gain groups `gains`), the FMU
as a black box (`fmu`), the lockstep loop (`lockstep`, its compiled variant `compiled_loop`), the result set
on disk (`outputs`, `units`), and the FMU alone on recorded inputs (`replay`).

May import: `cosim.views` and `cosim.rating` (handing them plain data), `cosim.shared`, `plant`,
`modelDescription`. Never the studies or the command line above it.
"""
