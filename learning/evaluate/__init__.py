"""Evaluation of a trained CE model: paper Tables II-IV and Figs. 8-9."""
