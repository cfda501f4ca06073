"""Presentation only: experiment results as markdown, csv, json and figures (one module per
experiment; files: writing them; figures: the paper's Figures 4-8)."""
