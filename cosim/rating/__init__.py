"""Ratings: how close a simulated curve is to a reference curve, as numbers.

Owns the ISO/TS 18571 metric (`iso18571`) and the rating of curves and files with it (`curves`). A new
rating metric goes here. Plain arrays in, scores out: may import only `cosim.shared` (reading a table) and
`modelDescription`; never the run core, the studies or the views.
"""
