"""The controller's interface, the bottom layer: what the FMU, the plant and the co-simulation all agree on.

Owns the tables (`tables`, the single source of truth) and the generators of modelDescription.xml and the
FMU's documentation (`generate`, `fmi3`, `documentation`, `node_figure`, `summary`, `author_table`), the
occupant's body segments and their frames (`body`) and the joint-angle kinematics from three nodes per body
part (`kinematics`), the one definition the plant and the FMU's numpy oracle both use. Private: the numpy
reference of the FMU (`_reference`), for the benchmarks and the tests only.

Imports nothing of `plant` or `cosim`.
"""
