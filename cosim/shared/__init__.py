"""The bottom of `cosim`: process-wide plumbing that every layer above may use.

Owns signal handling (`signals`: SIGINT and SIGTERM as `Interrupted`, critical steps with both deferred) and
plain file access (`files`: reading a table, writing one file atomically). Imports nothing of `cosim`,
`plant` or `modelDescription`.
"""
