"""Matplotlib figures (PNG) for the commands; the Agg backend, no screen needed."""

import matplotlib

matplotlib.use("Agg")
