"""Views: what a person looks at, drawn from plain data (time series, summaries, scene states).

Owns the figures (`plots`), the animation and key-frame strips (`animation`) and the one-page validation
report (`report`). A new plot goes here. The run core and the studies hand the views plain data or a
callback (the report's rating); the views may import only `cosim.shared` (writing a file atomically) and
`modelDescription`, never the run core, the studies or the ratings.
"""
