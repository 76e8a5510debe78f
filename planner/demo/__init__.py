"""``kickflip demo``: the whole story on the embedded lab data.

``pipeline``  the stages' computations (through the public API), each a frozen, typed result
``writer``    the report: one markdown section per stage result, with its figures and saved results
"""
