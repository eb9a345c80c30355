"""Rendering: tables (Markdown, CSV, LaTeX, text), the reproduction beside the paper, and
figures (the only place matplotlib is imported).
"""
