"""Figures and tables for users: PNG, CSV, Markdown."""
