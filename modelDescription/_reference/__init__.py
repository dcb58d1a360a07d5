"""Private: the numpy reference of the FMU's semantics (`controller`), a test oracle.

Only the benchmarks (`cosim.studies.bench`) and the tests may import it (the `protected` contract in
pyproject.toml): the product's code runs the FMU itself, never its twin. It sits inside the interface package
because it depends on nothing but the interface (the tables and `modelDescription.kinematics`, the joint-angle
definition that the plant and the FMU share), so no layer above can leak into the oracle.
"""
from modelDescription._reference.controller import FORCE_MODES, INPUT_MODES, MODES, ReferenceController

__all__ = ["ReferenceController", "MODES", "INPUT_MODES", "FORCE_MODES"]
