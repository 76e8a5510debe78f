"""Design (``kickflip design``): the flick that best separates a pair of effects one recording
cannot tell apart, with the predicted separation in units of the noise.

`design_pair` designs the flick for one pair (`planner.design.search`), on the CasADi functions
of `planner.design.functions`; `design_recording` diagnoses a recording and designs for every
pair it reports not identifiable (`planner.design.report`).
"""

from kickflip.planner.design.search import DesignFlick, PairDesign, Separation, design_pair

__all__ = ["DesignFlick", "PairDesign", "Separation", "design_pair"]
