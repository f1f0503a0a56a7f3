"""Watching runs: Rerun recordings and viewers, the run folder on disk, summaries, live
status and the paper-style report.
"""
