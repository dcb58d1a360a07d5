"""Studies: many runs of the run core and what is concluded from them.

Owns the paper's validation matrix and its checks (`validate`, the scenario sets `sets`, the delay study
`physiology`), parameter sweeps (`sweep`), gain tuning (`tune`, its objective `objective`), the study
configuration files (`configs`), the Dask workers that run them (`parallel`), and the benchmarks (`bench`).

A new study goes here, as a module beside `sweep` and `tune`. May import: `cosim.core`, `cosim.views`,
`cosim.rating`, `cosim.shared`, `plant`, `modelDescription`; the benchmarks alone may also import the FMU's
numpy reference (`modelDescription._reference`). Never the command line.
"""
