"""Planning and the command line: the NLPs (fit, diagnose, plan, sweep) and `kickflip`."""
