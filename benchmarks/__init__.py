"""Benchmarks: speed and accuracy studies, run as ``python -m benchmarks [--quick]``.

Each study is a module here exposing ``TITLE: str`` and ``run(quick: bool) -> str``
(a markdown section body with the figures measured in that run; progress goes
to stderr).  The harness writes ``benchmarks/RESULTS.md``.
"""
