"""Matplotlib figures (headless, Agg backend); imported only by commands that plot."""
import matplotlib

matplotlib.use('Agg')
