"""Benchmarks (`python -m cosim bench`), and the studies that measure the model rather than use it:
`python -m cosim.studies.bench.<name>` for findings_map, sensitivity, convergence, throughput and twin.

The only code besides the tests that may import the FMU's numpy reference (`modelDescription._reference`).
"""
